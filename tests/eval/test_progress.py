from tactbench.eval.progress import format_duration, interleaved, seconds_left


def test_waiting_jobs_cost_their_methods_mean_shared_by_the_workers():
    finished = [("touchanything", 60.0), ("touchanything", 80.0), ("hull", 1.0)]
    # 3 touchanything jobs at 70 s and 2 hull jobs at 1 s, on 2 workers
    waiting = ["touchanything"] * 3 + ["hull"] * 2
    assert seconds_left(finished, waiting, 2) == (3 * 70.0 + 2 * 1.0) / 2


def test_a_method_not_seen_yet_costs_the_mean_of_all_and_one_job_uses_one_worker():
    assert seconds_left([("a", 10.0), ("b", 30.0)], ["c"], 4) == 20.0
    assert seconds_left([], ["a"], 2) is None
    assert seconds_left([("a", 5.0)], [], 2) == 0.0


def test_format_duration():
    assert [format_duration(s) for s in (0.4, 59.4, 61, 3599, 3600, 3900)] == \
        ["0 s", "59 s", "1 min", "1 h 00 min", "1 h 00 min", "1 h 05 min"]


def test_interleaved_takes_one_job_of_each_method_per_round():
    jobs = [("ta", 0), ("ta", 1), ("ta", 2), ("hull", 0), ("hull", 1), ("to", 0)]
    order = interleaved(jobs, lambda j: j[0])
    assert order == [("ta", 0), ("hull", 0), ("to", 0), ("ta", 1), ("hull", 1), ("ta", 2)]
    assert sorted(order) == sorted(jobs)
