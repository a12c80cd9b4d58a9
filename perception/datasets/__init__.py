"""Synthetic image datasets of the workspace with exact instance labels (COCO format)."""
