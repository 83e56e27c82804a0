# @package method
# diffuser_keycond's settings on KUKA (merged over conf/method/diffuser_keycond.yaml when task=kuka_stack).
# KUKA has no neighbour search over its demonstrations (Task.neighbour_features): K_y from
# the mean square of the upper level's errors against each window's own keys.
ky_reference: truth
ky_estimator: mean_square
