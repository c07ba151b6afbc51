from vsvision.vision.thread_split import ThreadSplit, pool


def test_the_split_rests_after_losses_in_a_row_then_tries_again():
    """A second thread that runs after the caller (its wait as long as its own half) three
    times in a row: the next 4 calls run in one thread, then the split is tried again; a
    call that pays in between resets the count."""
    s = ThreadSplit(losses=3, rest=4)
    assert s.use()
    s.record(1.0, 0.9)
    s.record(1.0, 0.9)
    s.record(1.0, 0.1)                      # paid: the count starts again
    s.record(1.0, 0.9)
    s.record(1.0, 0.9)
    assert s.use()
    s.record(1.0, 0.9)                      # three in a row
    assert [s.use() for _ in range(5)] == [False, False, False, False, True]


def test_one_pool_per_process():
    assert pool() is pool()
