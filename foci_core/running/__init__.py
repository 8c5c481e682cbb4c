"""Running a recipe: the pipeline and its stages, the parts built for a run, demo collection, evaluation
and where its episodes run, run folders, checkpoints, ablations, and the process's signals and timers."""
