# No tree (point tasks). Robot tasks select one: tree=drawer, tree=door, tree=hand_designed
name: none
leaves: {}
