"""Scores the field reports: segmentation metrics (:mod:`.segments`) and trial
metrics — repeatability, tracking, insertion, skills (:mod:`.trials`)."""
