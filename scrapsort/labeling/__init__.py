"""``scrapsort label``: the labeling and training web UI (the paper's Fig. 5).

store.py keeps the labels (one JSON file per image, written atomically, with a revision that
stops two tabs from overwriting each other) and exports them as COCO; autolabel.py turns a
model's masks into editable polygons; jobs.py runs training jobs as detached processes whose
state lives on disk; server.py is the local HTTP server and static/ the page it serves.
"""
