# @package _global_
# hgpmp with Diffuser-style inpainting of the start state and goal position (method.inpaint),
# in training and in every reverse step, on top of their tight soft observations in the prior;
# by default the network's x0 may move the plan's start by a few hundredths of a unit
ablation_name: inpaint_endpoints
method:
  inpaint: true
