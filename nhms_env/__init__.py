"""nhms_env package."""
