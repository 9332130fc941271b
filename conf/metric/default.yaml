# Cholesky MLP metric (paper Fig. 2 and App. B.1): the defaults of rmpcli/config/schema.py (MetricCfg and
# MetricPathCfg), the one place; `rmp fit-metric --help` lists them. metric.loss=path fine-tunes M through
# rollouts (rmpcli/learn/path.py, docs/benchmarks/path_loss.md).
{}
