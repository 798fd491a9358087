"""people_detector."""
