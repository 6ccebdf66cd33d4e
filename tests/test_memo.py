"""BoundedMemo: a pure function's results by key, at most a few, least recently used dropped first."""

from lfdia_drake.common.memo import BoundedMemo


def test_a_memo_calls_make_once_per_key_and_drops_the_least_recently_used():
    calls = []

    def square(x):
        def make():
            calls.append(x)
            return x * x
        return make

    memo = BoundedMemo(2)
    assert [memo.get(x, square(x)) for x in (1, 2, 1, 3)] == [1, 4, 1, 9]
    assert calls == [1, 2, 3]  # 1 came again from the memo
    assert memo.get(1, square(1)) == 1 and calls == [1, 2, 3]  # 1 was used after 2: 2 was dropped for 3
    assert memo.get(2, square(2)) == 4 and calls == [1, 2, 3, 2]
