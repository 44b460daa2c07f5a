# The paper's protocols (`--profile paper`, the default): every task's own defaults, which follow the
# reference evaluation (eval/grasp/task.py, eval/refer/task.py, eval/control/bc.py,
# eval/imitate/task.py, eval/intent/task.py say where each comes from). A section here overrides them.
grasp: {}
refer: {}
control: {}
imitate: {}
intent: {}
