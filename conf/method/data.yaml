# The data itself (hdiff/planners/data_windows.py): every evaluation task's own held-out
# window scored as a plan, the ceiling under the strict rule; nothing to train.
kind: data
prediction: x0         # unused (no network); kept so the config validates like the others
inpaint: false
