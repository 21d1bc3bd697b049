"""Study configuration (validated TOML) and the study pipeline."""
