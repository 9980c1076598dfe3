"""The benchmark report of `make bench` (bench/run_all.py): runner, markdown, one module a section."""
