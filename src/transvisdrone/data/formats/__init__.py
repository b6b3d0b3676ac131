"""Annotation formats: each module turns one layout's label files into `Labels` by 0-based frame."""
