"""Device drivers and their desktop fakes (kept import-free so importing drivers is cheap)."""
