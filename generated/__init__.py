"""Generated models (written by `solardeploy generate`; see manifest.json)."""
