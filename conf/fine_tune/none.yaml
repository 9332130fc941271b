# @package _global_
# The learned leaves as fitted alone (the default): no fine-tune through the tree.
{}
