"""Datasets: one task per object, and the resumable JSON-lines result store."""
