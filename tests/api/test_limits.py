"""The rate limit's buckets: per address, refilled, evicted once full again, bounded."""

from __future__ import annotations

from gaintune.api.limits import TokenBuckets, address_key


class Clock:
    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


def test_a_bucket_refills_at_its_rate_and_says_when_the_next_request_may_go() -> None:
    clock = Clock()
    buckets = TokenBuckets(60, clock)  # one a second
    assert all(buckets.take("a") == 0.0 for _ in range(60))
    assert buckets.take("a") == 1.0
    clock.now_s += 0.5
    assert buckets.take("a") == 0.5
    clock.now_s += 0.5
    assert buckets.take("a") == 0.0


def test_buckets_full_again_are_evicted_and_their_count_stays_bounded() -> None:
    """A fresh key per request (the old limiter keyed on the token) left a bucket
    behind forever; now one refill time later they are gone."""
    clock = Clock()
    buckets = TokenBuckets(60, clock, max_buckets=1000)
    for i in range(900):
        buckets.take(f"address:10.0.{i // 256}.{i % 256}")
    assert len(buckets.buckets) == 900
    clock.now_s += 60.0  # full again: the same as no bucket
    buckets.take("address:192.0.2.1")
    assert list(buckets.buckets) == ["address:192.0.2.1"]
    for i in range(5000):  # more addresses at once than the bound: they share one bucket
        buckets.take(f"address:10.1.{i // 256}.{i % 256}")
    assert len(buckets.buckets) <= 1001


def test_an_address_is_its_host_and_an_ipv6_address_its_slash_64() -> None:
    assert address_key("192.0.2.7") == "address:192.0.2.7"
    assert address_key("::ffff:192.0.2.7") == "address:192.0.2.7"
    assert address_key("2001:db8:1:2:aaaa::1") == address_key("2001:db8:1:2:bbbb::9")
    assert address_key("2001:db8:1:2::1") != address_key("2001:db8:1:3::1")
    assert address_key(None) == "address:unknown"
