"""The labeling page end to end in a real headless Chromium (Debian's package, via Playwright):
train a model from the page and use it; draw a polygon, save, reload and find it; auto-label
and edit the proposals."""

import os
import shutil
import threading

import pytest
from labeling_images import WriteImages

from scrapsort.labeling.server import LabelingApp, MakeServer
from scrapsort.labeling.store import LabelStore

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None and os.environ.get("CI"):
    raise RuntimeError("CI must install Debian's chromium (.ci/run does)")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on this machine")


@pytest.fixture
def page_and_data(tmp_path):
    from playwright.sync_api import sync_playwright

    truths = WriteImages(tmp_path, 4)
    store = LabelStore(tmp_path)
    for name in ("000000.png", "000001.png", "000002.png"):  # Labeled earlier, verified.
        store.Save(name, 0, [{"class": c, "polygon": p, "verified": True}
                             for c, p in truths[name]])
    server = MakeServer(LabelingApp(store), "127.0.0.1", 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True,
                                             args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        errors = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(f"http://127.0.0.1:{server.server_address[1]}/")
        yield page, truths, tmp_path, server.server_address[1]
        assert not errors, errors
        browser.close()
    server.shutdown()
    server.server_close()


def _Open(page, name):
    page.click(f'li.image-item[data-name="{name}"]')
    page.wait_for_function(f"window.labeler.ready() && window.labeler.imageName() === '{name}'")


def _ClickAt(page, x, y, **options):
    point = page.evaluate(f"window.labeler.imageToClient({x}, {y})")
    page.mouse.click(point["x"], point["y"], **options)


def test_train_draw_save_reload_and_auto_label(page_and_data):
    page, truths, data_dir, port = page_and_data
    # Train a colour model on the three verified images from the page, and use it.
    page.select_option("#job-kind", "svm-hsv")
    page.click("#btn-train")
    page.wait_for_selector('li.job[data-status="done"], li.job[data-status="failed"]',
                           timeout=120_000)
    assert page.get_attribute("li.job", "data-status") == "done", page.inner_text("li.job")
    page.click('li.job[data-status="done"] .btn-promote')
    page.wait_for_selector("li.job.active")

    _Open(page, "000003.png")
    assert page.evaluate("window.labeler.instances()") == []

    # Draw the second piece (a CuAl) by hand: class key 2, N, a vertex per click, Enter.
    piece_class, polygon = truths["000003.png"][1]
    assert piece_class == "CuAl"
    clicked = polygon[::3]
    page.keyboard.press("2")
    page.keyboard.press("n")
    for x, y in clicked:
        _ClickAt(page, x, y)
    page.keyboard.press("Enter")
    assert page.evaluate("window.labeler.dirty()")
    page.keyboard.press("Control+s")
    page.wait_for_function("document.getElementById('status').textContent.startsWith('Saved')")
    assert not page.evaluate("window.labeler.dirty()")

    page.reload()
    _Open(page, "000003.png")
    (instance,) = page.evaluate("window.labeler.instances()")
    assert instance["class"] == "CuAl" and instance["verified"] is True
    assert len(instance["polygon"]) == len(clicked)
    for (x, y), (u, v) in zip(instance["polygon"], clicked, strict=True):
        assert abs(x - u) < 1.0 and abs(y - v) < 1.0  # A click lands within a pixel.
    assert page.get_attribute('li.image-item[data-name="000003.png"]',
                              "data-status") == "labeled"

    # Auto-label the image: editable, unverified polygons of the pieces.
    page.click("#btn-autolabel")
    page.wait_for_function(
        "document.getElementById('status').textContent.startsWith('Auto-labeled')")
    instances = page.evaluate("window.labeler.instances()")
    proposals = [i for i in instances if not i["verified"]]
    assert len(proposals) >= 3 and all(i["source"].startswith("auto:") for i in proposals)
    assert [i for i in instances if i["verified"]] == [instance]  # The hand-drawn one stays.

    # Edit a proposal: select it, drag its first vertex, accept it with V.
    target = proposals[0]
    xs, ys = zip(*target["polygon"], strict=True)
    _ClickAt(page, sum(xs) / len(xs), sum(ys) / len(ys))
    x0, y0 = target["polygon"][0]
    start = page.evaluate(f"window.labeler.imageToClient({x0}, {y0})")
    end = page.evaluate(f"window.labeler.imageToClient({x0 + 4}, {y0 + 3})")
    page.mouse.move(start["x"], start["y"])
    page.mouse.down()
    page.mouse.move(end["x"], end["y"], steps=5)
    page.mouse.up()
    page.keyboard.press("v")
    edited = next(i for i in page.evaluate("window.labeler.instances()")
                  if i["id"] == target["id"])
    assert edited["verified"] is True
    assert abs(edited["polygon"][0][0] - (x0 + 4)) < 1.0
    assert abs(edited["polygon"][0][1] - (y0 + 3)) < 1.0
    page.keyboard.press("Control+z")  # Undo takes the acceptance back.
    undone = next(i for i in page.evaluate("window.labeler.instances()")
                  if i["id"] == target["id"])
    assert undone["verified"] is False
