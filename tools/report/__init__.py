"""`dragon report paper`: the paper's figures and tables beside ours (registry.py: sections, page.py: HTML)."""
