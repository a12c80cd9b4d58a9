"""Scoring of instance classifiers against labeled datasets (Table I)."""
