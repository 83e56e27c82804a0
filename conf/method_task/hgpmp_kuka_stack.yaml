# @package method
# hgpmp's settings on KUKA (merged over conf/method/hgpmp.yaml when task=kuka_stack).
# The grasp and release keys must be met to ~2 cm at the tool: the residual is projected
# to vanish at the key states (hdiff/planners/hgpmp.py, docs/kuka.md).
residual: projected
# KUKA has no neighbour search over its demonstrations (Task.neighbour_features): K_y from
# the mean square of the upper level's errors against each window's own keys.
ky_reference: truth
ky_estimator: mean_square
