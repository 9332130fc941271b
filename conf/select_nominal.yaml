select_nominal:
  nominal: auto   # auto: least mean DTW to the others; or a demo index to force one
