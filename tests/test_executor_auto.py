"""`executor: auto` (the default): a local pool only where each worker gets enough episodes to
pay its warm-up back."""

from foci_core.recipes.sections import ExecutorSection
from foci_core.running.executors import AUTO_EPISODES_PER_WORKER, auto_executor


def test_auto_is_the_default_and_resolves_by_the_episodes_pending():
    assert ExecutorSection().type == "auto"
    per = AUTO_EPISODES_PER_WORKER
    assert auto_executor(2 * per - 1, cores=2) == ("serial", 0)  # a second worker would not pay for itself
    assert auto_executor(2 * per, cores=2) == ("local", 2)
    assert auto_executor(1000, cores=2) == ("local", 2)  # never more workers than cores
    assert auto_executor(75, cores=2) == ("serial", 0)  # the quickstart keeps its warm simulator
    assert auto_executor(3 * per, cores=16) == ("local", 3)  # nor more than the episodes pay for
    assert auto_executor(1000, workers=3, cores=16) == ("local", 3)  # executor.workers caps it
    assert auto_executor(1000, workers=1, cores=16) == ("serial", 0)
    assert auto_executor(1000, cores=1) == ("serial", 0)
