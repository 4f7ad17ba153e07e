"""File formats: tracks CSV, calibration YAML, atomic writes, video frames."""
