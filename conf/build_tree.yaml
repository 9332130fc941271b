build_tree:
  allow_uncertified: false   # refuse learned leaves whose certificate failed unless true
  goal: mean_shift           # a learned leaf's goal: the mean of the demos' end points in the object frame
