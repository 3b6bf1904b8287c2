"""Package data for hpsp: material, weapon and scenario tables (TOML)."""
