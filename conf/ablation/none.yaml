# @package _global_
# reference hgpmp, nothing changed
ablation_name: none
