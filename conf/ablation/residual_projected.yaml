# @package _global_
# hgpmp's residual conditioned on zero at the key states (method.residual=projected, KUKA's
# default): the network shapes the plan between the keys, within K_y, instead of moving it
# anywhere; on Maze2D the default lets it move the whole plan (residual=data)
ablation_name: residual_projected
method:
  residual: projected
