# r-mvp, `released` recipe, read over base.yaml (vanilla ViT blocks: compiling gains little)
model: {model: r-mvp, compile: false}
trainer: {default_root_dir: runs/released/r-mvp}
