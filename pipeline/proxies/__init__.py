"""Proxy evaluation datasets rendered with MuJoCo and written in the real datasets' layouts, so the
real loaders are what read them: `python -m pipeline proxy-grasp|proxy-refer --out DIR`."""
