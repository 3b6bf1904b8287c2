"""Navigation graph queries: connected components and shortest paths."""

import heapq
import itertools
import math

import numpy as np
import pytest

from hpsp.platform.world import generate_arena, generate_building


def dijkstra_length(nav, start, goal):
    adj = nav.neighbours()
    best, heap = {start: 0.0}, [(0.0, start)]
    while heap:
        d, node = heapq.heappop(heap)
        if node == goal:
            return d
        if d > best[node]:
            continue
        for nxt, length in adj[node]:
            if d + length < best.get(nxt, math.inf):
                best[nxt] = d + length
                heapq.heappush(heap, (d + length, nxt))
    return math.inf


@pytest.mark.parametrize("generate", [generate_arena, generate_building])
def test_paths_are_shortest_and_connected_and_cached(generate):
    nav = generate(3).nav
    ids = sorted(nav.nodes)
    rng = np.random.default_rng(0)
    lengths = {(e.a, e.b): e.length for e in nav.edges}
    lengths.update({(b, a): v for (a, b), v in list(lengths.items())})
    for _ in range(60):
        a, b = (str(x) for x in rng.choice(ids, 2, replace=False))
        path = nav.shortest_path(a, b)
        assert path[0] == a and path[-1] == b
        walked = sum(lengths[(u, v)] for u, v in itertools.pairwise(path))
        assert walked == pytest.approx(dijkstra_length(nav, a, b), abs=1e-9)
        assert nav.shortest_path(a, b) == path  # the cached copy is the same path
        assert b in nav.reachable(a)
    nav.add_node("island", (1e3, 1e3, 0.0), "room", 0, "nowhere")
    assert nav.reachable("island") == {"island"}
    with pytest.raises(ValueError, match="not reachable"):
        nav.shortest_path(ids[0], "island")
