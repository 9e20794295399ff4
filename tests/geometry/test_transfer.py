"""The line transfer of one tensor given as nested floats (transfer.transfer_lines_scalar: the
lanes formula on floats, for fewer than SMALL lines) equals the array path, and steps aside
for what it does not handle: undefined transfers, epipoles that need LAPACK, too many lines,
anything but nested floats; errors stay the array path's."""

from __future__ import annotations

import numpy as np
import pytest

from app.geometry import lines_transfer
from app.geometry.camera import project_line
from app.geometry.lines import join
from app.geometry.transfer import SMALL, transfer_lines, transfer_lines_scalar
from app.geometry.trifocal import trifocal_from_cameras, validate_tensor, validate_vectors


def _workload(rng: np.random.Generator, n: int, noise: float = 0.0,
              scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    P = rng.normal(size=(3, 3, 4))
    T = trifocal_from_cameras(P).tensor
    T = (T + noise * rng.normal(size=T.shape)) * scale
    L = join(rng.normal(size=(n, 4)), rng.normal(size=(n, 4)))
    return T, project_line(P[1], L) * 3.7, project_line(P[2], L) / 5.0


def _array_path(T: np.ndarray, lj: np.ndarray, lk: np.ndarray):
    return transfer_lines(validate_tensor(T), validate_vectors(lj, "lines_j"),
                          validate_vectors(lk, "lines_k"))


class TestTransferLines:
    @pytest.mark.parametrize("noise", (0.0, 1e-9, 1e-4, 1e-2))
    def test_equals_the_array_path(self, rng, noise):
        seen_warning = False
        for n in (1, 2, SMALL - 1):
            for scale in (1.0, 1e-90, 1e90):
                T, lj, lk = _workload(rng, n, noise, scale)
                got = transfer_lines_scalar(T.tolist(), lj.tolist(), lk.tolist())
                if got is None:        # far from the manifold the epipoles may need LAPACK
                    assert noise >= 1e-2
                    continue
                want = _array_path(T, lj, lk)
                assert got.values.shape == want.values.shape == (n, 3)
                np.testing.assert_allclose(got.values, want.values, rtol=0, atol=1e-13)
                np.testing.assert_allclose(got.conditioning, want.conditioning, rtol=1e-12)
                assert got.defined.tolist() == want.defined.tolist()
                assert got.codes.tolist() == want.codes.tolist()
                assert got.warnings == want.warnings
                seen_warning |= bool(got.warnings)
        if noise <= 1e-9:
            assert not seen_warning
        elif noise == 1e-4:
            assert seen_warning       # the "not trifocal" warning, when it is due, on this path

    def test_the_route_function_takes_it_and_gives_the_same(self, rng):
        T, lj, lk = _workload(rng, 2, 1e-9)
        a = lines_transfer(T.tolist(), lj.tolist(), lk.tolist())
        b = lines_transfer(T, lj, lk)                    # arrays: the array path
        np.testing.assert_allclose(a.transfer.values, b.transfer.values, atol=1e-13)
        assert a.diagnostics.condition["min_relative_size"] == pytest.approx(
            b.diagnostics.condition["min_relative_size"], rel=1e-12)
        assert a.diagnostics.warnings == b.diagnostics.warnings
        assert a.diagnostics.degeneracies == b.diagnostics.degeneracies

    def test_steps_aside(self, rng):
        T, lj, lk = _workload(rng, 3)
        Tl, jl, kl = T.tolist(), lj.tolist(), lk.tolist()
        assert transfer_lines_scalar(Tl, jl, kl) is not None
        many = _workload(rng, SMALL)
        assert transfer_lines_scalar(many[0].tolist(), many[1].tolist(), many[2].tolist()) is None
        assert transfer_lines_scalar(Tl, jl, kl[:2]) is None                  # lengths differ
        assert transfer_lines_scalar(Tl, [[1, 0, 0]] * 3, kl) is None         # ints
        assert transfer_lines_scalar(Tl, jl[:2] + [[float("nan"), 0.0, 1.0]], kl) is None
        assert transfer_lines_scalar(Tl, jl[:2] + [[0.0, 0.0, 0.0]], kl) is None
        assert transfer_lines_scalar(Tl, [], []) is None
        assert transfer_lines_scalar(T, jl, kl) is None                      # an array
        assert transfer_lines_scalar(Tl, jl[0], kl[0]) is None               # not a list of lines
        random = validate_tensor(rng.normal(size=(3, 3, 3)))                 # epipoles need eigh
        assert transfer_lines_scalar(random.tolist(), jl, kl) is None

    def test_undefined_transfers_go_to_the_array_path(self, rng):
        # l_j through e21 and l_k through e31 (Theorem 1a): l_i vanishes; the array path names it
        P = rng.normal(size=(3, 3, 4))
        T = trifocal_from_cameras(P).tensor
        C1 = np.linalg.svd(P[0])[2][-1]
        X = rng.normal(size=4)
        L = join(C1, X)                                   # a line of space through C1
        lj, lk = project_line(P[1], L), project_line(P[2], L)
        assert transfer_lines_scalar(T.tolist(), [lj.tolist()], [lk.tolist()]) is None
        r = lines_transfer(T.tolist(), [lj.tolist()], [lk.tolist()])
        assert r.transfer.defined.tolist() == [False]
        assert r.transfer.degeneracies() == lines_transfer(T, [lj], [lk]).transfer.degeneracies()

    @pytest.mark.parametrize("bad", [
        {"lines_j": [[0.0, 0.0, 0.0]]},
        {"lines_j": [[1.0, 2.0]]},
        {"lines_k": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]},
        {"tensor": [[[0.0] * 3] * 3] * 3},
    ])
    def test_errors_are_the_array_paths(self, rng, bad):
        T, lj, lk = _workload(rng, 1)
        body = {"tensor": T.tolist(), "lines_j": lj.tolist(), "lines_k": lk.tolist(), **bad}
        with pytest.raises(Exception) as from_lists:
            lines_transfer(body["tensor"], body["lines_j"], body["lines_k"])
        with pytest.raises(Exception) as from_arrays:
            lines_transfer(np.array(body["tensor"]), np.array(body["lines_j"]),
                           np.array(body["lines_k"]))
        assert type(from_lists.value) is type(from_arrays.value)
        assert str(from_lists.value) == str(from_arrays.value)

    @pytest.mark.parametrize("shape", [(1,), (2, 2), (SMALL - 1,), (SMALL,), (3, 3)])
    def test_diagnostics_of_few_and_many_items_alike(self, rng, shape):
        # a few items read their sizes and codes as lists, more by reductions: the same verdicts
        # (a line pair through the epipoles e21, e31 has no transfer: Theorem 1a)
        v = trifocal_from_cameras(rng.normal(size=(3, 3, 4)))
        lj, lk = rng.normal(size=(2,) + shape + (3,))
        first = (0,) * len(shape)
        for degenerate in (False, True):
            if degenerate:
                lj[first] = np.cross(v.epipoles["21"], rng.normal(size=3))
                lk[first] = np.cross(v.epipoles["31"], rng.normal(size=3))
            out = lines_transfer(v.tensor, lj, lk)
            d = out.diagnostics
            assert d.condition == {"min_relative_size":
                                   float(out.transfer.conditioning.min())}
            named = [x["code"] for x in d.as_dict()["degeneracies"]]
            assert named == (["epipolar_lines_of_view_i"] if degenerate else [])
            assert d.warnings == out.transfer.warnings == []
        # a tensor that is not trifocal: its warning in the diagnostics
        out = lines_transfer(rng.normal(size=(3, 3, 3)), lj, lk)
        assert out.diagnostics.warnings == out.transfer.warnings
        assert "not trifocal" in out.diagnostics.warnings[0]
