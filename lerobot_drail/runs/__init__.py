"""Run folders and evaluation: the run folder's layout, written and read in one module
(`checkpoint`), seeded vectorised evaluation (`evaluation`) and its `eval_info.json` schema
(`eval_schema`), and each checkpoint's provenance (`provenance`)."""
