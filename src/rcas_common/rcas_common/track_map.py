"""Track map: GeoJSON LineStrings (WGS84) projected to a metric CRS.

A track is one LineString; its track position ``s`` is the distance along the
polyline from its first vertex, in metres of the projected CRS. A GNSS fix
becomes ``s`` by orthogonal projection onto the nearest track, and ``s``
becomes latitude, longitude and heading again by interpolation.

The metric CRS is the UTM zone of the map's centroid (WGS84 / UTM, EPSG 326xx
north, 327xx south): over a city network its scale error is below 0.1 %, far
below GNSS noise, and its metres are what pyproj, QGIS and the operator's GIS
share.
"""

from __future__ import annotations

import hashlib
import json
import math
from bisect import bisect_left, bisect_right
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from pyproj import CRS, Geod, Transformer

from rcas_common.paths import share_file

_GEOD = Geod(ellps='WGS84')

# What every node judges a tram by: its top speed in service, and how far from every
# track (inside the map) a tram may report itself before it is not on one (misbehaviour).
MAX_TRAM_SPEED_MPS = 80.0 / 3.6
OFF_TRACK_M = 50.0
NEAR_CELL_M = 5.0   # the cells of TrackMap.within_distance
RUNNING_SIDES = ('right', 'left')   # on which side of a double-track street trams run


class TrackMapError(ValueError):
    """A map file or feature that cannot be used, with the feature named."""


@dataclass(frozen=True)
class Track:
    """One track of the map, in the projected CRS.

    Attributes:
        track_id: Map id of the track (the feature's ``id`` or its index).
        xy: Vertex coordinates, shape (N, 2), metres east/north.
        s: Cumulative distance at each vertex, shape (N,), s[0] = 0.
        altitude: Vertex altitudes in metres, or None where the map has none.
        heading: True heading of each segment (deg clockwise from north, shape
            (N-1,)); UTM grid north differs from true north by the meridian
            convergence (about 2 degrees in Ostrava).
    """

    track_id: str
    xy: np.ndarray
    s: np.ndarray
    altitude: np.ndarray | None
    heading: np.ndarray

    @property
    def length_m(self) -> float:
        return float(self.s[-1])


@dataclass(frozen=True)
class Projection:
    """A point projected orthogonally onto a track."""

    track_id: str
    s_m: float
    lateral_m: float  # signed: positive left of the direction of increasing s
    distance_m: float  # unsigned distance from the point to the track
    ux: float = 1.0    # unit direction of increasing s at the foot (map CRS)
    uy: float = 0.0


@dataclass(frozen=True)
class TrackPoint:
    """A position on a track as WGS84 coordinates and heading."""

    latitude_deg: float
    longitude_deg: float
    heading_deg: float  # direction of increasing s, clockwise from north
    altitude_m: float  # NaN where the map has no heights


@dataclass(frozen=True)
class MapReport:
    """What loading found."""

    ways: int
    tracks: int  # after splitting ways that end inside another
    length_km: float
    crs: str
    dropped_duplicate_vertices: int
    junctions: int = 0      # nodes where three or more track ends meet (switch candidates)
    switches: int = 0       # junctions with a diverging move (a toe with two legs)
    crossings: int = 0      # four ends passable straight through only
    dead_ends: int = 0      # track ends that meet no other track
    blocked_ends: int = 0   # ends that meet others but allow no smooth move (kinks, bad joins)
    split_ways: int = 0     # ways split where another way ends inside them
    id_key: str = 'id'      # where the track ids came from (see ID_KEYS)
    connections: int = 0    # connectivity relations stated by the map (0: inferred from geometry)

    def __str__(self) -> str:
        topology = (f'connectivity from {self.connections} stated relations' if self.connections
                    else 'connectivity inferred from geometry')
        return (f'{self.ways} ways ({self.tracks} tracks after {self.split_ways} splits), ids from {self.id_key}, '
                f'{self.length_km:.1f} km, {self.junctions} junctions of 3+ ends '
                f'({self.switches} with a diverging move, {self.crossings} crossings), '
                f'{self.dead_ends} dead ends, {self.blocked_ends} blocked ends, {topology}, CRS {self.crs}, '
                f'{self.dropped_duplicate_vertices} duplicate vertices dropped')


@dataclass(frozen=True)
class End:
    """One end of a track at a node: which=0 the start (s = 0), which=1 the end."""

    track_id: str
    which: int

    @property
    def leaving_direction(self) -> int:
        """Direction along the track when leaving the node through this end."""
        return 1 if self.which == 0 else -1


@dataclass(frozen=True)
class Leg:
    """A stretch of one track driven in one direction; s runs from s_from to s_to."""

    track_id: str
    direction: int
    s_from: float
    s_to: float

    @property
    def length_m(self) -> float:
        return abs(self.s_to - self.s_from)


def place_on(path: Sequence[Leg], d: float) -> tuple[Leg, float]:
    """The leg and track position ``d`` metres along a path of legs (held at its ends)."""
    if not path:
        raise TrackMapError('a path needs at least one leg')
    d = max(d, 0.0)
    for leg in path:
        if d <= leg.length_m or leg is path[-1]:
            return leg, leg.s_from + leg.direction * min(d, leg.length_m)
        d -= leg.length_m
    raise AssertionError('unreachable')


def default_map_path(name: str = 'depot_straight.geojson') -> Path:
    """Path of a map shipped with this package."""
    return share_file('rcas_common', f'maps/{name}')


def load_map(path: str | Path) -> TrackMap:
    """The map of a file, built once per process: the nodes of one tram share it.

    A map is read-only once built; a file changed on disk is loaded again.
    """
    p = Path(path).resolve()
    try:
        st = p.stat()
    except OSError as exc:
        raise TrackMapError(f'cannot read map {p}: {exc}') from exc
    return _load_cached(str(p), st.st_mtime_ns, st.st_size)


@lru_cache(maxsize=8)
def _load_cached(path: str, _mtime_ns: int, _size: int) -> TrackMap:
    return TrackMap.from_geojson_file(path)


def utm_crs_for(lon_deg: float, lat_deg: float) -> CRS:
    """The WGS84 / UTM zone CRS containing a point."""
    zone = int(math.floor((lon_deg + 180.0) / 6.0)) % 60 + 1
    return CRS.from_epsg((32600 if lat_deg >= 0.0 else 32700) + zone)


@dataclass(frozen=True)
class Corridor:
    """Where a point lies within ``width_m`` of some track, answered from a raster.

    A lookup is two multiplications and a byte: for a radio that must set aside, before
    decoding, the stations that cannot be on any track, and for a decision that must know
    quickly that a tram is on one. A point within ``width_m`` of a track is always inside;
    one inside is at most ``outer_m`` from a track (the width, the index spacing and two
    cell diagonals). Outside the raster (the map's extent and the width) nothing is inside.
    """

    width_m: float
    cell_m: float
    outer_m: float
    lat_min_deg: float
    lon_min_deg: float
    cells_per_deg_lat: float
    cells_per_deg_lon: float
    rows: int
    cols: int
    cells: bytes          # one bit a cell, row-major, least significant bit first

    def __contains__(self, lat_lon: tuple[float, float]) -> bool:
        i = (lat_lon[0] - self.lat_min_deg) * self.cells_per_deg_lat
        j = (lat_lon[1] - self.lon_min_deg) * self.cells_per_deg_lon
        if not (0.0 <= i < self.rows and 0.0 <= j < self.cols):   # also False for NaN
            return False
        k = int(i) * self.cols + int(j)
        return bool(self.cells[k >> 3] >> (k & 7) & 1)


def _corridor(lat: np.ndarray, lon: np.ndarray, width_m: float, cell_m: float, spacing_m: float) -> Corridor:
    """The raster of :class:`Corridor` from track points ``spacing_m`` or less apart."""
    m_per_deg_lat = 111_320.0
    # a longitude degree shrinks towards the pole: the cell is sized where a degree is
    # shortest, so no cell is narrower than cell_m (none within the width is missed)
    m_per_deg_lon = m_per_deg_lat * math.cos(math.radians(float(np.max(np.abs(lat)))))
    # a point within width of the track is within this of a track point; 1 % for the
    # degree lengths (WGS84 against the sphere, the latitude span of a city)
    reach = 1.01 * width_m + spacing_m
    margin = reach + 2.0 * cell_m
    lat_min = float(lat.min()) - margin / m_per_deg_lat
    lon_min = float(lon.min()) - margin / m_per_deg_lon
    per_lat, per_lon = m_per_deg_lat / cell_m, m_per_deg_lon / cell_m
    rows = int((float(lat.max()) - lat_min) * per_lat + margin / cell_m) + 1
    cols = int((float(lon.max()) - lon_min) * per_lon + margin / cell_m) + 1
    ci = np.unique(np.stack([((lat - lat_min) * per_lat).astype(int),
                             ((lon - lon_min) * per_lon).astype(int)], axis=1), axis=0)
    k = int(math.ceil(reach / cell_m)) + 1
    marks = np.zeros((rows, cols), dtype=np.uint8)
    for di in range(-k, k + 1):
        for dj in range(-k, k + 1):
            # the nearest two points of the two cells can be
            if math.hypot(max(abs(di) - 1, 0), max(abs(dj) - 1, 0)) * cell_m <= reach:
                marks[np.clip(ci[:, 0] + di, 0, rows - 1), np.clip(ci[:, 1] + dj, 0, cols - 1)] = 1
    # a point in a marked cell: within two cell diagonals of a cell within reach of a track
    # point; 1 % for the cells' spread in metres across the map
    outer = 1.01 * (reach + 2.0 * math.sqrt(2.0) * cell_m)
    return Corridor(width_m, cell_m, outer, lat_min, lon_min, per_lat, per_lon, rows, cols,
                    np.packbits(marks.ravel(), bitorder='little').tobytes())


class PointGrid:
    """Points hashed into square cells: those within a radius of a position, the distance
    to the nearest, the pairs closer than a distance.

    What the map asks of a k-d tree, in numpy and a dict: importing scipy.spatial for
    its k-d tree took 35 MiB of every node's memory (bench/memory.py). A query looks at
    the cells the radius touches: a dict look-up each for a few, one pass over the
    occupied cells for many.
    """

    def __init__(self, points: np.ndarray, cell_m: float = 25.0) -> None:
        self.data = np.asarray(points, dtype=float).reshape(-1, 2)
        if not len(self.data):
            raise TrackMapError('a point grid needs at least one point')
        self.mins, self.maxes = self.data.min(axis=0), self.data.max(axis=0)
        self.cell_m = cell_m
        cells = np.floor((self.data - self.mins) / cell_m).astype(np.int64)
        self._cols = int(cells[:, 1].max()) + 1
        key = cells[:, 0] * self._cols + cells[:, 1]
        self._order = np.argsort(key, kind='stable')
        keys, first, count = np.unique(key[self._order], return_index=True, return_counts=True)
        self._cell_i, self._cell_j = keys // self._cols, keys % self._cols
        self._first, self._end = first, first + count
        self._span = {int(k): (int(a), int(b)) for k, a, b in zip(keys, first, first + count)}
        self._py: tuple[list[int], list[float], list[float]] | None = None   # within_few's lists

    def _cells(self, x: float, y: float, r: float) -> tuple[int, int, int, int]:
        """The cells (rows i0..i1, columns j0..j1) a radius about (x, y) touches."""
        c = self.cell_m
        i0, i1 = max(int(math.floor((x - r - self.mins[0]) / c)), 0), int(math.floor((x + r - self.mins[0]) / c))
        j0 = max(int(math.floor((y - r - self.mins[1]) / c)), 0)
        j1 = min(int(math.floor((y + r - self.mins[1]) / c)), self._cols - 1)
        return i0, i1, j0, j1

    def _candidates(self, x: float, y: float, r: float) -> np.ndarray:
        i0, i1, j0, j1 = self._cells(x, y, r)
        if i1 < i0 or j1 < j0:
            return np.zeros(0, dtype=np.int64)
        if (i1 - i0 + 1) * (j1 - j0 + 1) <= 64:
            spans = [got for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)
                     if (got := self._span.get(i * self._cols + j)) is not None]
        else:
            sel = np.flatnonzero((self._cell_i >= i0) & (self._cell_i <= i1)
                                 & (self._cell_j >= j0) & (self._cell_j <= j1))
            spans = list(zip(self._first[sel].tolist(), self._end[sel].tolist()))
        if not spans:
            return np.zeros(0, dtype=np.int64)
        return np.concatenate([self._order[a:b] for a, b in spans])

    def within(self, x: float, y: float, r: float) -> np.ndarray:
        """Indices of the points at most ``r`` from (x, y), in no particular order."""
        idx = self._candidates(x, y, r)
        d = self.data[idx] - (x, y)
        return idx[np.einsum('ij,ij->i', d, d) <= r * r]

    def within_few(self, x: float, y: float, r: float) -> list[int] | None:
        """:meth:`within` for a radius of a few cells, as Python ints in Python floats (the
        same points: the same arithmetic), where numpy's dispatch costs more than the work;
        None when the radius spans more than 64 cells."""
        i0, i1, j0, j1 = self._cells(x, y, r)
        if i1 < i0 or j1 < j0:
            return []
        if (i1 - i0 + 1) * (j1 - j0 + 1) > 64:
            return None
        if self._py is None:
            self._py = (self._order.tolist(), self.data[:, 0].tolist(), self.data[:, 1].tolist())
        order, px, py = self._py
        r2, out = r * r, []
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                span = self._span.get(i * self._cols + j)
                if span is None:
                    continue
                for k in order[span[0]:span[1]]:
                    dx, dy = px[k] - x, py[k] - y
                    if dx * dx + dy * dy <= r2:
                        out.append(k)
        return out

    def nearest_distance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest point."""
        # near the points (a GNSS fix on its track), the cells within one cell size hold
        # the nearest: a point found within that radius is nearer than any outside it
        near = self.within(x, y, self.cell_m)
        if len(near):
            d = self.data[near] - (x, y)
            return math.sqrt(float(np.einsum('ij,ij->i', d, d).min()))
        # the nearest point is no farther than the farthest corner of the nearest cell, and
        # lies in a cell whose nearest corner is no farther than that
        half = 0.5 * self.cell_m
        cx = self.mins[0] + (self._cell_i + 0.5) * self.cell_m - x
        cy = self.mins[1] + (self._cell_j + 0.5) * self.cell_m - y
        gx, gy = np.maximum(np.abs(cx) - half, 0.0), np.maximum(np.abs(cy) - half, 0.0)
        low = gx * gx + gy * gy
        high = float(((np.abs(cx) + half) ** 2 + (np.abs(cy) + half) ** 2).min())
        sel = np.flatnonzero(low <= high)
        idx = np.concatenate([self._order[a:b] for a, b in zip(self._first[sel].tolist(), self._end[sel].tolist())])
        d = self.data[idx] - (x, y)
        return math.sqrt(float(np.einsum('ij,ij->i', d, d).min()))

    def pairs_within(self, r: float) -> list[tuple[int, int]]:
        """Every pair (i, j), i < j, of points at most ``r`` apart."""
        return [(i, int(j)) for i, (x, y) in enumerate(self.data) for j in self.within(x, y, r) if j > i]


class TrackMap:
    """Tracks in a metric CRS with projection queries.

    Build it with :meth:`from_geojson_file` or :meth:`from_geojson`.
    """

    def __init__(self, tracks: dict[str, Track], crs: CRS, dropped: int = 0,
                 join_tolerance_m: float = 1.0, smooth_angle_deg: float = 150.0,
                 tangent_m: float = 8.0, routes: dict[str, tuple[str, ...]] | None = None,
                 connections: Sequence[Connection] = (), id_key: str = 'id') -> None:
        """Build the map and its graph.

        Args:
            tracks: The ways, projected.
            crs: Their metric CRS.
            dropped: Duplicate vertices dropped while loading (reported).
            join_tolerance_m: Track ends closer than this meet at one node; an end
                this close to another track's interior splits that track there.
            smooth_angle_deg: A move between two ends at a node is allowed only if
                their outgoing tangents are at least this far apart (the track
                continues smoothly); never between a switch's two legs.
            tangent_m: Length over which an end's tangent is taken.
            routes: Route names per way id (OSM @relations refs), for scenarios.
            connections: Connectivity the map states (railway topology exports): then
                the moves are exactly these, ways are not split, nothing is inferred.
            id_key: Where the ids came from, for the report.
        """
        if not tracks:
            raise TrackMapError('the map has no tracks')
        self.digest = ''   # set by from_geojson: SHA-256 (16 hex) of the map's content
        self.crs = crs
        self._fouling: dict[tuple, float] = {}
        self._corridors: dict[tuple[float, float], Corridor] = {}
        self._located: dict[tuple[float, float, float], tuple[Projection, ...]] = {}
        self._xy_of: dict[tuple[float, float], tuple[float, float]] = {}
        self._running: dict[str, dict[str, int]] = {}
        self._to_xy = Transformer.from_crs(CRS.from_epsg(4326), crs, always_xy=True)
        self._to_lonlat = Transformer.from_crs(crs, CRS.from_epsg(4326), always_xy=True)
        self.join_tolerance_m = join_tolerance_m
        ways = len(tracks)
        if connections:
            splits = 0   # a topological export: its ways end where they connect
        else:
            tracks, splits = _split_at_t_junctions(tracks, join_tolerance_m)
        self.tracks = tracks
        self.routes = {tid: (routes or {}).get(tid.split('#')[0], ()) for tid in tracks}
        self._ids = list(tracks)
        self._build_segments()
        self.nodes, self.node_of = _cluster_ends(tracks, join_tolerance_m)
        if connections:
            self.moves = _stated_moves(tracks, connections)
        else:
            self.moves = _allowed_moves(tracks, self.nodes, smooth_angle_deg, tangent_m)
        junctions = [n for n in self.nodes if len(n) >= 3]
        switches = sum(1 for n in junctions if any(len(self.moves[e]) >= 2 for e in n))
        crossings = sum(1 for n in junctions if len(n) == 4 and all(len(self.moves[e]) == 1 for e in n))
        dead = sum(1 for n in self.nodes if len(n) == 1)
        blocked = sum(1 for n in self.nodes if len(n) > 1 for e in n if not self.moves[e])
        self.report = MapReport(
            ways=ways, tracks=len(tracks),
            length_km=sum(t.length_m for t in tracks.values()) / 1000.0,
            crs=f'{crs.name} (EPSG:{crs.to_epsg()})', dropped_duplicate_vertices=dropped,
            junctions=len(junctions), switches=switches, crossings=crossings, dead_ends=dead,
            blocked_ends=blocked, split_ways=splits, id_key=id_key, connections=len(connections))

    def _build_segments(self) -> None:
        starts, ends, s0, owner = [], [], [], []
        for k, tid in enumerate(self._ids):
            t = self.tracks[tid]
            starts.append(t.xy[:-1])
            ends.append(t.xy[1:])
            s0.append(t.s[:-1])
            owner.append(np.full(len(t.xy) - 1, k))
        self._a = np.concatenate(starts)
        self._d = np.concatenate(ends) - self._a
        self._len2 = np.einsum('ij,ij->i', self._d, self._d)
        self._s0 = np.concatenate(s0)
        self._owner = np.concatenate(owner)
        self._k = {tid: k for k, tid in enumerate(self._ids)}
        self._seg_first = np.concatenate([[0], np.cumsum([len(self.tracks[i].xy) - 1 for i in self._ids])])
        # Spatial index: points every <= 5 m along every segment, each naming its segment.
        seg_len = np.sqrt(self._len2)
        n = np.maximum(np.ceil(seg_len / 5.0).astype(int), 1)
        seg_of = np.repeat(np.arange(len(seg_len)), n + 1)
        frac = np.concatenate([np.linspace(0.0, 1.0, k + 1) for k in n])
        pts = self._a[seg_of] + frac[:, None] * self._d[seg_of]
        self._index = PointGrid(pts)
        self._index_seg = seg_of
        self._index_spacing = 2.5  # max distance from any track point to an index point
        # The same geometry as Python floats, for the queries on a few segments that every
        # estimator and decision asks at 10 Hz (a track position, a fix on a hypothesis'
        # window): numpy's dispatch costs more than the arithmetic there.
        self._seg_py = list(zip(self._a[:, 0].tolist(), self._a[:, 1].tolist(), self._d[:, 0].tolist(),
                                self._d[:, 1].tolist(), self._len2.tolist()))
        self._s0_py = self._s0.tolist()
        self._track_py = {tid: (t.s.tolist(), t.xy[:, 0].tolist(), t.xy[:, 1].tolist(), t.heading.tolist(),
                                int(self._seg_first[self._k[tid]]))
                          for tid, t in self.tracks.items()}
        self._near: dict[tuple[int, int], float] = {}   # fine cell: how far its points may be from a track
        self._owner_py: list[int] | None = None        # nearby's, made at its first call
        self._index_seg_py: list[int] = []

    # -- loading ---------------------------------------------------------------

    @classmethod
    def from_geojson_file(cls, path: str | Path, **options: Any) -> TrackMap:
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding='utf-8'))
        except OSError as exc:
            raise TrackMapError(f'cannot read map {path}: {exc}') from exc
        except json.JSONDecodeError as exc:
            raise TrackMapError(f'map {path} is not valid JSON: {exc}') from exc
        return cls.from_geojson(data, source=str(path), **options)

    @classmethod
    def from_geojson(cls, data: dict[str, Any], source: str = '<geojson>', **options: Any) -> TrackMap:
        """Load a FeatureCollection of LineStrings ([lon, lat] or [lon, lat, alt])."""
        if not isinstance(data, dict) or data.get('type') != 'FeatureCollection':
            raise TrackMapError(f'{source}: expected a GeoJSON FeatureCollection')
        raw: list[tuple[str, np.ndarray]] = []
        routes: dict[str, tuple[str, ...]] = {}
        features = [f for f in (data.get('features') or []) if isinstance(f, dict)]
        lines = [(i, f) for i, f in enumerate(features) if (f.get('geometry') or {}).get('type') == 'LineString']
        id_key = _id_key([f for _, f in lines])   # points, polygons: not tracks
        relations = [f for f in features if (f.get('properties') or {}).get('type') == 'netRelation']
        for index, feature in lines:
            fid = _feature_id(feature, id_key, index)
            geometry = feature['geometry']
            coords = geometry.get('coordinates') or []
            if len(coords) < 2:
                raise TrackMapError(f'{source}: feature {fid}: LineString with fewer than 2 points')
            try:
                arr = np.array([[float(c) for c in p[:3]] + [math.nan] * (3 - len(p[:3]))
                                for p in coords], dtype=float)
            except (TypeError, ValueError) as exc:
                raise TrackMapError(f'{source}: feature {fid}: bad coordinate: {exc}') from exc
            if not np.all(np.isfinite(arr[:, :2])):
                raise TrackMapError(f'{source}: feature {fid}: NaN or infinite coordinate')
            if np.any(np.abs(arr[:, 0]) > 180.0) or np.any(np.abs(arr[:, 1]) > 90.0):
                raise TrackMapError(f'{source}: feature {fid}: coordinate outside WGS84 range')
            raw.append((fid, arr))
            refs = []
            for rel in (feature.get('properties') or {}).get('@relations') or []:
                ref = (rel.get('reltags') or {}).get('ref') if isinstance(rel, dict) else None
                if ref:
                    refs.append(str(ref))
            routes[fid] = tuple(sorted(set(refs)))
        if not raw:
            raise TrackMapError(f'{source}: no LineString features')
        every = np.concatenate([a for _, a in raw])
        crs = utm_crs_for(float(np.mean(every[:, 0])), float(np.mean(every[:, 1])))
        to_xy = Transformer.from_crs(CRS.from_epsg(4326), crs, always_xy=True)
        tracks: dict[str, Track] = {}
        dropped = 0
        for fid, arr in raw:
            x, y = to_xy.transform(arr[:, 0], arr[:, 1])
            xy = np.column_stack([x, y])
            seg = np.hypot(*np.diff(xy, axis=0).T)
            keep = np.concatenate([[True], seg > 1e-3])  # repeated vertices carry no geometry
            dropped += int(np.count_nonzero(~keep))
            xy, alt, lonlat = xy[keep], arr[keep, 2], arr[keep, :2]
            if len(xy) < 2:
                raise TrackMapError(f'{source}: feature {fid}: zero-length LineString')
            _check_no_overlap(xy, f'{source}: feature {fid}')
            s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
            has_alt = bool(np.all(np.isfinite(alt)))
            if fid in tracks:
                raise TrackMapError(f'{source}: feature id {fid} appears twice')
            azimuth, _, _ = _GEOD.inv(lonlat[:-1, 0], lonlat[:-1, 1], lonlat[1:, 0], lonlat[1:, 1])
            heading = np.mod(np.asarray(azimuth, dtype=float), 360.0)
            tracks[fid] = Track(fid, xy, s, alt if has_alt else None, heading)
        connections = [_connection(f, tracks, source) for f in relations]
        out = cls(tracks, crs, dropped, routes=routes, connections=connections, id_key=id_key, **options)
        # One identity for one map, whichever node loaded it: estimator, braking and
        # collision compare it, so a graph on two different maps judges nothing.
        canonical = json.dumps(data, sort_keys=True, separators=(',', ':')).encode()
        out.digest = hashlib.sha256(canonical).hexdigest()[:16]
        return out

    # -- coordinates -------------------------------------------------------------

    def to_xy(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        x, y = self._to_xy.transform(lon_deg, lat_deg)
        return float(x), float(y)

    def to_latlon(self, x: float, y: float) -> tuple[float, float]:
        lon, lat = self._to_lonlat.transform(x, y)
        return float(lat), float(lon)

    def to_latlon_many(self, xy: np.ndarray) -> np.ndarray:
        """:meth:`to_latlon` of an (n, 2) array of points at once: (n, 2) of lat, lon."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        lon, lat = self._to_lonlat.transform(xy[:, 0], xy[:, 1])
        return np.stack([np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)], axis=1)

    def corridor(self, width_m: float, cell_m: float = 25.0) -> Corridor:
        """The points within ``width_m`` of some track (:class:`Corridor`), built once."""
        key = (width_m, cell_m)
        got = self._corridors.get(key)
        if got is None:
            pts = self._index.data
            lon, lat = self._to_lonlat.transform(pts[:, 0], pts[:, 1])
            got = self._corridors[key] = _corridor(np.asarray(lat), np.asarray(lon), width_m, cell_m,
                                                    self._index_spacing)
        return got

    # -- queries -----------------------------------------------------------------

    def project(self, lat_deg: float, lon_deg: float,
                track_ids: Iterable[str] | None = None) -> Projection:
        """Orthogonal projection of a WGS84 point onto the nearest track.

        Args:
            lat_deg: Latitude of the point.
            lon_deg: Longitude of the point.
            track_ids: Restrict the search to these tracks (all when None).
        """
        return self.project_xy(*self.to_xy(lat_deg, lon_deg), track_ids=track_ids)

    def project_xy(self, x: float, y: float,
                   track_ids: Iterable[str] | None = None) -> Projection:
        """Orthogonal projection onto the nearest track (of track_ids, when given)."""
        wanted = None if track_ids is None else {self._k[t] for t in track_ids if t in self._k}
        for radius in (30.0, 300.0):
            segs = self._segments_near(x, y, radius)
            if wanted is not None:
                segs = segs[np.isin(self._owner[segs], list(wanted))]
            if segs.size:
                best = self._project(x, y, segs)
                if best.distance_m <= radius - self._index_spacing:
                    return best
        segs = np.arange(len(self._a))
        if wanted is not None:
            segs = segs[np.isin(self._owner, list(wanted))]
        return self._project(x, y, segs)

    def covers(self, x: float, y: float, margin_m: float = 100.0) -> bool:
        """Whether a point lies within the map's extent (its tracks' bounding box and a
        margin): outside it, no track here says anything about the point."""
        lo, hi = self._index.mins, self._index.maxes
        return bool(lo[0] - margin_m <= x <= hi[0] + margin_m and lo[1] - margin_m <= y <= hi[1] + margin_m)

    def distance_to_nearest(self, x: float, y: float) -> float:
        """Distance to the nearest track, within the index spacing (2.5 m) and fast."""
        return self._index.nearest_distance(x, y)

    def within_distance(self, x: float, y: float, distance_m: float) -> bool:
        """Whether ``distance_to_nearest(x, y) <= distance_m``, answered for most points on
        or near a track from a remembered bound of their 5 m cell: a point is no farther
        from the tracks than its cell's centre is, plus half the cell's diagonal."""
        key = (math.floor(x / NEAR_CELL_M), math.floor(y / NEAR_CELL_M))
        bound = self._near.get(key)
        if bound is None:
            if len(self._near) >= 65536:   # bounded: a long run visits new cells for good
                self._near.clear()
            centre = self._index.nearest_distance((key[0] + 0.5) * NEAR_CELL_M, (key[1] + 0.5) * NEAR_CELL_M)
            bound = self._near[key] = centre + NEAR_CELL_M / math.sqrt(2.0)
        return bound <= distance_m or self._index.nearest_distance(x, y) <= distance_m

    def nearby(self, x: float, y: float, radius_m: float) -> list[Projection]:
        """The nearest point of every track within radius_m, nearest first."""
        hits = self._index.within_few(x, y, radius_m + self._index_spacing)
        if hits is not None:
            return self._nearby_few(x, y, radius_m, hits)
        return self._nearby_vectorised(x, y, radius_m)

    def _nearby_vectorised(self, x: float, y: float, radius_m: float) -> list[Projection]:
        """:meth:`nearby` in numpy, for a radius of many index cells."""
        segs = self._segments_near(x, y, radius_m + self._index_spacing)
        if not len(segs):
            return []
        # every segment at once, then the nearest per track (the first of equals, as argmin)
        u, dist2, cross = self._foot(x, y, segs)
        owner = self._owner[segs]
        order = np.lexsort((dist2, owner))
        firsts = order[np.r_[True, owner[order][1:] != owner[order][:-1]]]
        out = [self._projection(int(segs[j]), float(u[j]), float(dist2[j]), float(cross[j]))
               for j in firsts if dist2[j] <= radius_m * radius_m]
        return sorted(out, key=lambda p: p.distance_m)

    def _nearby_few(self, x: float, y: float, radius_m: float, hits: list[int]) -> list[Projection]:
        """:meth:`nearby` over the segments of a few index points, in Python floats with
        :meth:`_foot`'s arithmetic (the estimator's births ask it at up to 10 Hz, twice): the
        same projections to the last bit, in the same order."""
        if self._owner_py is None:
            self._owner_py, self._index_seg_py = self._owner.tolist(), self._index_seg.tolist()
        owner, seg_of = self._owner_py, self._index_seg_py
        best: dict[int, tuple[float, int, float, float]] = {}
        for i in sorted({seg_of[k] for k in hits}):
            ax, ay, dx, dy, len2 = self._seg_py[i]
            rx, ry = x - ax, y - ay
            u = (rx * dx + ry * dy) / len2
            u = 0.0 if u < 0.0 else 1.0 if u > 1.0 else u
            ox, oy = rx - u * dx, ry - u * dy
            d2 = ox * ox + oy * oy
            o = owner[i]
            got = best.get(o)
            if got is None or d2 < got[0]:     # the first of equals, as the lexsort has it
                best[o] = (d2, i, u, dx * ry - dy * rx)
        r2 = radius_m * radius_m
        out = [self._projection(i, u, d2, cross) for _, (d2, i, u, cross) in sorted(best.items()) if d2 <= r2]
        return sorted(out, key=lambda p: p.distance_m)

    def nearby_latlon(self, lat_deg: float, lon_deg: float, radius_m: float) -> tuple[Projection, ...]:
        """:meth:`nearby` of a WGS84 position, remembered: a CAM's position is judged at
        every decision tick until the next CAM comes (1-10 Hz against 10 Hz), and
        projecting it is most of a decision's time."""
        key = (lat_deg, lon_deg, radius_m)
        hit = self._located.get(key)
        if hit is None:
            if len(self._located) >= 4096:   # bounded: old positions do not come back
                self._located.clear()
            hit = self._located[key] = tuple(self.nearby(*self.xy_of_latlon(lat_deg, lon_deg), radius_m))
        return hit

    def xy_of_latlon(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """:meth:`to_xy`, remembered as :meth:`nearby_latlon` is: a CAM's position is
        looked at by every tram that hears it, at every tick until the next one."""
        key = (lat_deg, lon_deg)
        hit = self._xy_of.get(key)
        if hit is None:
            if len(self._xy_of) >= 4096:
                self._xy_of.clear()
            hit = self._xy_of[key] = self.to_xy(lat_deg, lon_deg)
        return hit

    def project_on(self, track_id: str, x: float, y: float, s_lo: float = -math.inf,
                   s_hi: float = math.inf) -> Projection:
        """Projection onto one track, restricted to the stretch s_lo..s_hi."""
        self._track(track_id)
        s, _, _, _, first = self._track_py[track_id]
        n = len(s)
        # bisect as searchsorted, NaN included (sorted last: bisect_right gives n by itself)
        i0 = min(max(bisect_right(s, s_lo) - 1, 0), n - 2)
        i1 = min(max(bisect_left(s, s_hi) if s_hi == s_hi else n, 1), n - 1)
        lo, hi = first + i0, first + max(i1, i0 + 1)
        if hi - lo > 24:
            return self._project(x, y, np.arange(lo, hi))
        # The arithmetic of _foot, one segment at a time: the same values to the last bit.
        best, best_d2, best_u, best_cross = lo, math.inf, 0.0, 0.0
        for i, (ax, ay, dx, dy, len2) in enumerate(self._seg_py[lo:hi], lo):
            rx, ry = x - ax, y - ay
            u = (rx * dx + ry * dy) / len2
            u = 0.0 if u < 0.0 else 1.0 if u > 1.0 else u
            ox, oy = rx - u * dx, ry - u * dy
            d2 = ox * ox + oy * oy
            if d2 < best_d2:
                best, best_d2, best_u, best_cross = i, d2, u, dx * ry - dy * rx
        return self._projection(best, best_u, best_d2, best_cross)

    def _segments_near(self, x: float, y: float, radius: float) -> np.ndarray:
        hits = self._index.within(x, y, radius)
        return np.unique(self._index_seg[hits]) if len(hits) else np.zeros(0, dtype=int)

    def _foot(self, x: float, y: float, segs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per segment: the foot's fraction along it, squared distance, side (cross product)."""
        a, d, len2 = self._a[segs], self._d[segs], self._len2[segs]
        rel = np.array([x, y]) - a
        u = (np.einsum('ij,ij->i', rel, d) / len2).clip(0.0, 1.0)
        off = rel - u[:, None] * d
        return u, np.einsum('ij,ij->i', off, off), d[:, 0] * rel[:, 1] - d[:, 1] * rel[:, 0]

    def _projection(self, i: int, u: float, dist2: float, cross: float) -> Projection:
        dist = math.sqrt(dist2)
        _, _, dx, dy, len2 = self._seg_py[i]
        seg = math.sqrt(len2)
        return Projection(
            track_id=self._ids[int(self._owner[i])],
            s_m=self._s0_py[i] + u * seg,
            lateral_m=math.copysign(dist, cross) if dist > 0.0 else 0.0,
            distance_m=dist,
            ux=dx / seg, uy=dy / seg,
        )

    def _project(self, x: float, y: float, segs: np.ndarray) -> Projection:
        u, dist2, cross = self._foot(x, y, segs)
        j = int(np.argmin(dist2))
        return self._projection(int(segs[j]), float(u[j]), float(dist2[j]), float(cross[j]))

    # -- graph -------------------------------------------------------------------

    def successors(self, track_id: str, direction: int) -> list[tuple[str, int]]:
        """Where a tram driving along track_id in direction can go at the track's end."""
        return [(e.track_id, e.leaving_direction) for e in self.moves[End(track_id, 1 if direction > 0 else 0)]]

    def predecessors(self, track_id: str, direction: int) -> list[tuple[str, int]]:
        """The tracks (and directions) from which a tram arrives onto track_id driving in direction."""
        return [(t, -d) for t, d in self.successors(track_id, -direction)]

    def paths_ahead(self, track_id: str, s_m: float, direction: int, length_m: float,
                    max_paths: int = 64) -> list[list[Leg]]:
        """Every path of length_m ahead of a position (shorter where a track ends)."""
        t = self._track(track_id)
        end_s = t.length_m if direction > 0 else 0.0
        first = Leg(track_id, direction, s_m, end_s if abs(end_s - s_m) < length_m
                    else s_m + direction * length_m)
        out: list[list[Leg]] = []
        stack = [([first], length_m - first.length_m)]
        while stack and len(out) < max_paths:
            path, left = stack.pop()
            last = path[-1]
            nexts = self.successors(last.track_id, last.direction) if left > 1e-9 else []
            nexts = [n for n in nexts if all(leg.track_id != n[0] for leg in path)]  # no loops
            if not nexts:
                out.append(path)
                continue
            for tid, d in nexts:
                nt = self.tracks[tid]
                s0 = 0.0 if d > 0 else nt.length_m
                s1 = s0 + d * min(left, nt.length_m)
                stack.append((path + [Leg(tid, d, s0, s1)], left - abs(s1 - s0)))
        return out

    def running_directions(self, side: str = 'right', within_m: tuple[float, float] = (2.0, 7.0),
                           step_m: float = 20.0) -> dict[str, int]:
        """The direction trams drive each track of a double-track street in, when the network
        runs on ``side`` ('right': the parallel track is on the driver's left). Tracks with no
        parallel track beside them for most of their length (single track, terminal loops,
        junction pieces) are not in the result: either direction. Computed once per side.

        Each sample along a track votes for the side of the parallel tracks beside it, each
        weighed by how many samples it is beside: in pointwork a junction piece may pass
        nearer on the other side for a sample (the nearest one alone left Ostrava's
        way/323347764 beside way/323347763 unassigned, and a tram's estimate drove it the
        wrong way for 20 s, city seed 25)."""
        if side not in RUNNING_SIDES:
            raise TrackMapError(f'running side must be one of {RUNNING_SIDES}, got {side!r}')
        hit = self._running.get(side)
        if hit is not None:
            return hit
        out: dict[str, int] = {}
        for tid, track in self.tracks.items():
            seen: list[dict[str, int]] = []     # per sample: each parallel track beside it, its side
            for s in np.arange(step_m / 2.0, track.length_m, step_m):
                x, y, _ = self.xy_at(tid, float(s))
                ux, uy = self.tangent_at(tid, float(s))
                here: dict[str, int] = {}
                for proj in self.nearby(x, y, within_m[1]):
                    if proj.track_id == tid or proj.distance_m < within_m[0] or proj.track_id in here:
                        continue
                    if abs(proj.ux * ux + proj.uy * uy) < 0.95:
                        continue   # not parallel (a crossing or a switch's diverging leg)
                    px, py, _ = self.xy_at(proj.track_id, proj.s_m)
                    here[proj.track_id] = 1 if ux * (py - y) - uy * (px - x) > 0.0 else -1   # +1: on the left
                seen.append(here)
            # each track beside it weighs by how much of its length it runs beside it
            beside = Counter(k for here in seen for k in here)
            votes = 0
            for here in seen:
                lean = sum(side * beside[k] for k, side in here.items())
                votes += (lean > 0) - (lean < 0)
            if seen and abs(votes) > 0.5 * len(seen):
                left = 1 if votes > 0 else -1     # +1: the parallel track is left of increasing s
                out[tid] = left if side == 'right' else -left
        self._running[side] = out
        return out

    def xy_at(self, track_id: str, s_m: float) -> tuple[float, float, int]:
        """Projected (x, y) at s and the segment index; s is clamped to the track."""
        t = self._track(track_id)
        s = min(max(s_m, 0.0), t.length_m)
        ss, xs, ys, _, _ = self._track_py[track_id]
        i = min(max(bisect_right(ss, s) - 1, 0), len(ss) - 2)   # NaN: n, as searchsorted
        s0, s1 = ss[i], ss[i + 1]
        u = (s - s0) / (s1 - s0)
        x0, y0, x1, y1 = xs[i], ys[i], xs[i + 1], ys[i + 1]
        return x0 + u * (x1 - x0), y0 + u * (y1 - y0), i

    def mismatch(self, digest: str, track_id: str | None) -> str | None:
        """Why a position made on some map (its digest, its track id; either may be empty)
        cannot be read on this one, or None: the one check of every node that takes the
        estimator's track positions."""
        if digest and digest != self.digest:
            return f'the estimate is on map {digest}, mine is {self.digest}: one map_file for the whole tram'
        if track_id and track_id not in self.tracks:
            return f'the estimate is on track {track_id!r}, which my map does not have: one map_file for the whole tram'
        return None

    def tangent_at(self, track_id: str, s_m: float) -> tuple[float, float]:
        """Unit direction of increasing s at s, in the map's metric CRS."""
        t = self._track(track_id)
        _, _, i = self.xy_at(track_id, s_m)
        d = t.xy[i + 1] - t.xy[i]
        n = math.hypot(float(d[0]), float(d[1]))
        return float(d[0]) / n, float(d[1]) / n

    def grade_at(self, track_id: str, s_m: float, direction: int) -> float | None:
        """Grade (rise over run, + uphill driving in `direction`) at s; None without heights."""
        t = self._track(track_id)
        if t.altitude is None:
            return None
        _, _, i = self.xy_at(track_id, s_m)
        return direction * float(t.altitude[i + 1] - t.altitude[i]) / float(t.s[i + 1] - t.s[i])

    def fouling_distance_m(self, path: Sequence[Leg], d_merge_m: float, other_track_id: str,
                           separation_m: float = 3.5, step_m: float = 0.5, max_m: float = 120.0) -> float:
        """How far before a merge (``d_merge_m`` along ``path``) a tram on ``path`` starts to
        foul the other track: the last point behind the merge where the centrelines are
        closer than ``separation_m`` (two tram widths' clearance, ~3.5 m). 0 when the
        path comes from nowhere near it.

        It depends on the track geometry behind the merge only, not on where along the
        path the tram now is (a path's first leg starts at the tram): the walk goes back
        from the merge through the path's legs and on to the end of its first track, and
        the result is cached per merge, so a decision 10 times a second does the walk once.
        """
        leg_m, s_merge = place_on(path, d_merge_m)
        j = next(i for i, leg in enumerate(path) if leg is leg_m)
        behind = []   # the legs behind the merge, driven backwards
        for i in range(j, -1, -1):
            leg = path[i]
            s_near = s_merge if i == j else leg.s_to
            s_far = leg.s_from if i > 0 else (0.0 if leg.direction > 0 else self._track(leg.track_id).length_m)
            behind.append(Leg(leg.track_id, -leg.direction, s_near, s_far))
        key = (tuple(behind), other_track_id, separation_m, step_m, max_m)
        cached = self._fouling.get(key)
        if cached is not None:
            return cached
        reach = sum(leg.length_m for leg in behind)
        back = 0.0
        while back < max_m and back < reach:
            leg, s = place_on(behind, back + step_m)
            x, y, _ = self.xy_at(leg.track_id, s)
            if self.project_on(other_track_id, x, y).distance_m >= separation_m:
                break
            back += step_m
        self._fouling[key] = back
        return back

    def heading_at(self, track_id: str, s_m: float, direction: int = 1) -> float:
        """Heading (degrees from north, clockwise) of driving in ``direction`` at s: what
        :meth:`point_at` gives, without the WGS84 position."""
        _, _, i = self.xy_at(track_id, s_m)
        h = self._track_py[track_id][3][i]
        return h if direction > 0 else (h + 180.0) % 360.0

    def point_at(self, track_id: str, s_m: float, direction: int = 1) -> TrackPoint:
        """WGS84 position, heading and altitude at s along a track.

        The heading is that of driving in `direction` (+1: towards increasing s).
        """
        t = self._track(track_id)
        x, y, i = self.xy_at(track_id, s_m)
        lat, lon = self.to_latlon(x, y)
        heading = float(t.heading[i]) if direction > 0 else (float(t.heading[i]) + 180.0) % 360.0
        alt = math.nan
        if t.altitude is not None:
            alt = float(np.interp(min(max(s_m, 0.0), t.length_m), t.s, t.altitude))
        return TrackPoint(lat, lon, heading, alt)

    def grade_ahead(self, track_id: str, s_m: float, direction: int,
                    length_m: float) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
        """Grade (rise over run, + uphill in the driving direction) over length_m ahead of s.

        Returns:
            (starts, grades): distance ahead where each constant-grade piece
            starts (the first is 0) and its grade; None where the map has no heights.
        """
        t = self._track(track_id)
        if t.altitude is None:
            return None
        seg_len = np.diff(t.s)
        seg_grade = np.diff(t.altitude) / seg_len
        if direction < 0:
            # Driving towards decreasing s: walk the vertices backwards.
            starts_s, grades = t.s[::-1][:-1], -seg_grade[::-1]
            ahead = (s_m - starts_s)
        else:
            starts_s, grades = t.s[:-1], seg_grade
            ahead = starts_s - s_m
        # In driving order `ahead` increases; the piece containing s starts at 0 ahead.
        current = min(max(int(np.count_nonzero(ahead <= 0.0)) - 1, 0), len(grades) - 1)
        out_s, out_g = [0.0], [float(grades[current])]
        for a, g in zip(ahead[current + 1:], grades[current + 1:], strict=True):
            if a > length_m:
                break
            if g != out_g[-1]:
                out_s.append(float(a))
                out_g.append(float(g))
        return tuple(out_s), tuple(out_g)

    def _track(self, track_id: str) -> Track:
        try:
            return self.tracks[track_id]
        except KeyError:
            raise TrackMapError(f'unknown track id {track_id!r}') from None


# Where GeoJSON writers put a feature's id, in the order tried: the Feature's own
# ``id`` (RFC 7946), then properties ``id`` (railway exports, QGIS), ``@id`` (OSM
# overpass exports), ``ref`` (track numbers). A key is used only if every track
# has it and no two share it; otherwise the feature's index names it.
ID_KEYS = ('id', 'properties.id', 'properties.@id', 'properties.ref')


def _id_value(feature: dict[str, Any], key: str) -> str | None:
    if key == 'id':
        value = feature.get('id')
    else:
        value = (feature.get('properties') or {}).get(key.split('.', 1)[1])
    return None if value is None or value == '' else str(value)


def _id_key(lines: list[dict[str, Any]]) -> str:
    for key in ID_KEYS:
        values = [_id_value(f, key) for f in lines]
        if values and None not in values and len(set(values)) == len(values):
            return key
    return 'feature index'


def _feature_id(feature: dict[str, Any], key: str, index: int) -> str:
    return str(index) if key == 'feature index' else str(_id_value(feature, key))


@dataclass(frozen=True)
class Connection:
    """A connectivity relation a map states (railML 3 netRelation in GeoJSON): the end
    ``position_a`` (0: first vertex, 1: last) of track ``a`` meets the end ``position_b``
    of track ``b``; navigability 'Both', 'AB' (from a onto b only), 'BA' or 'None'."""

    a: str
    position_a: int
    b: str
    position_b: int
    navigability: str


def _connection(feature: dict[str, Any], tracks: dict[str, Track], source: str) -> Connection:
    p = feature.get('properties') or {}
    name = p.get('id', feature.get('id', '?'))
    try:
        c = Connection(str(p['elementA']), int(p['positionOnA']), str(p['elementB']), int(p['positionOnB']),
                       str(p.get('navigability', 'Both')))
    except (KeyError, TypeError, ValueError) as exc:
        raise TrackMapError(f'{source}: netRelation {name}: needs elementA, positionOnA, elementB, '
                            f'positionOnB ({exc})') from None
    for tid in (c.a, c.b):
        if tid not in tracks:
            raise TrackMapError(f'{source}: netRelation {name}: no track {tid!r}')
    if c.position_a not in (0, 1) or c.position_b not in (0, 1):
        raise TrackMapError(f'{source}: netRelation {name}: positionOnA/B must be 0 or 1')
    if c.navigability not in ('Both', 'AB', 'BA', 'None'):
        raise TrackMapError(f'{source}: netRelation {name}: navigability {c.navigability!r} '
                            "is not one of 'Both', 'AB', 'BA', 'None'")
    return c


def _stated_moves(tracks: dict[str, Track], connections: Sequence[Connection]) -> dict[End, list[End]]:
    """Moves exactly as the map states them: arriving at an end, the ends one may leave by."""
    moves: dict[End, list[End]] = {End(t, w): [] for t in tracks for w in (0, 1)}
    for c in connections:
        end_a, end_b = End(c.a, c.position_a), End(c.b, c.position_b)
        if c.navigability in ('Both', 'AB'):
            moves[end_a].append(end_b)
        if c.navigability in ('Both', 'BA'):
            moves[end_b].append(end_a)
    return moves


def heading_difference_deg(a: float, b: float) -> float:
    """Smallest absolute angle between two headings, in [0, 180]."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _check_no_overlap(xy: np.ndarray, name: str) -> None:
    """Reject a way that doubles back on itself (a turn of more than 170 degrees)."""
    d = np.diff(xy, axis=0)
    n = np.hypot(d[:, 0], d[:, 1])
    cos = np.einsum('ij,ij->i', d[:-1], d[1:]) / (n[:-1] * n[1:])
    bad = np.nonzero(cos < math.cos(math.radians(170.0)))[0]
    if bad.size:
        raise TrackMapError(f'{name}: self-overlapping way (it doubles back at vertex {int(bad[0]) + 1})')


def _sub_track(t: Track, tid: str, s_lo: float, s_hi: float) -> Track:
    """The part of a track between s_lo and s_hi, with new end vertices interpolated."""
    inner = (t.s > s_lo + 1e-6) & (t.s < s_hi - 1e-6)
    s_new = np.concatenate([[s_lo], t.s[inner], [s_hi]])
    xy = np.column_stack([np.interp(s_new, t.s, t.xy[:, 0]), np.interp(s_new, t.s, t.xy[:, 1])])
    alt = None if t.altitude is None else np.interp(s_new, t.s, t.altitude)
    idx = np.clip(np.searchsorted(t.s, s_new[:-1], side='right') - 1, 0, len(t.heading) - 1)
    return Track(tid, xy, s_new - s_lo, alt, t.heading[idx])


def _split_at_t_junctions(tracks: dict[str, Track], tol: float) -> tuple[dict[str, Track], int]:
    """Split every way inside which another way's end lies (an unsplit OSM way)."""
    ids = list(tracks)
    seg_a = np.concatenate([tracks[i].xy[:-1] for i in ids])
    seg_d = np.concatenate([np.diff(tracks[i].xy, axis=0) for i in ids])
    seg_owner = np.concatenate([np.full(len(tracks[i].xy) - 1, k) for k, i in enumerate(ids)])
    seg_s0 = np.concatenate([tracks[i].s[:-1] for i in ids])
    seg_len = np.hypot(seg_d[:, 0], seg_d[:, 1])
    n = np.maximum(np.ceil(seg_len / 5.0).astype(int), 1)
    seg_of = np.repeat(np.arange(len(seg_len)), n + 1)
    frac = np.concatenate([np.linspace(0.0, 1.0, k + 1) for k in n])
    grid = PointGrid(seg_a[seg_of] + frac[:, None] * seg_d[seg_of])
    cuts: dict[str, list[float]] = {}
    for k, tid in enumerate(ids):
        t = tracks[tid]
        for end in (t.xy[0], t.xy[-1]):
            hits = grid.within(float(end[0]), float(end[1]), tol + 2.5)
            segs = np.unique(seg_of[hits]) if len(hits) else np.zeros(0, dtype=int)
            segs = segs[seg_owner[segs] != k]
            for j in segs:
                rel = end - seg_a[j]
                u = min(max(float(rel @ seg_d[j]) / (seg_len[j] ** 2), 0.0), 1.0)
                if np.hypot(*(rel - u * seg_d[j])) > tol:
                    continue
                oid = ids[int(seg_owner[j])]
                s = float(seg_s0[j] + u * seg_len[j])
                if tol < s < tracks[oid].length_m - tol:
                    cuts.setdefault(oid, []).append(s)
    out: dict[str, Track] = {}
    for tid, t in tracks.items():
        if tid not in cuts:
            out[tid] = t
            continue
        edges = [0.0] + sorted(set(round(c, 3) for c in cuts[tid])) + [t.length_m]
        for n_, (lo, hi) in enumerate(zip(edges, edges[1:]), start=1):
            out[f'{tid}#{n_}'] = _sub_track(t, f'{tid}#{n_}', lo, hi)
    return out, len(cuts)


def _cluster_ends(tracks: dict[str, Track], tol: float) -> tuple[list[list[End]], dict[End, int]]:
    """Group track ends lying within tol of each other into nodes."""
    ends = [End(tid, w) for tid in tracks for w in (0, 1)]
    pts = np.array([tracks[e.track_id].xy[0 if e.which == 0 else -1] for e in ends])
    parent = list(range(len(ends)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in PointGrid(pts, max(tol, 1.0)).pairs_within(tol):
        parent[root(i)] = root(j)
    groups: dict[int, list[End]] = {}
    for i, e in enumerate(ends):
        groups.setdefault(root(i), []).append(e)
    nodes = list(groups.values())
    node_of = {e: n for n, group in enumerate(nodes) for e in group}
    return nodes, node_of


def _tangent(t: Track, which: int, length: float) -> np.ndarray:
    """Unit direction leaving the node into the track, over its first `length` metres."""
    s = min(length, t.length_m)
    if which == 0:
        a, b = t.xy[0], np.array([np.interp(s, t.s, t.xy[:, 0]), np.interp(s, t.s, t.xy[:, 1])])
    else:
        a = t.xy[-1]
        b = np.array([np.interp(t.length_m - s, t.s, t.xy[:, 0]), np.interp(t.length_m - s, t.s, t.xy[:, 1])])
    d = b - a
    return d / np.hypot(*d)


def _allowed_moves(tracks: dict[str, Track], nodes: list[list[End]], smooth_angle_deg: float,
                   tangent_m: float) -> dict[End, list[End]]:
    """For each end (arriving at its node), the ends one may leave through.

    A move is allowed only where the track continues smoothly: the two ends
    leave the node in nearly opposite directions. So a switch's toe leads to
    both legs and each leg to the toe, never leg to leg; a diamond crossing is
    passable straight through only.
    """
    limit = math.cos(math.radians(smooth_angle_deg))
    moves: dict[End, list[End]] = {}
    for group in nodes:
        tangents = {e: _tangent(tracks[e.track_id], e.which, tangent_m) for e in group}
        straight = _crossing_pairs(group, tangents)
        for a in group:
            if straight is not None:
                moves[a] = [straight[a]]   # a diamond crossing, however shallow: straight on only
            else:
                moves[a] = [b for b in group if b != a and float(tangents[a] @ tangents[b]) <= limit]
    return moves


def _crossing_pairs(group: list[End], tangents: dict[End, np.ndarray],
                    straight_deg: float = 175.0) -> dict[End, End] | None:
    """At four ends: if they pair up into two lines that each run straight through
    (ends at least straight_deg apart, each the other's best partner), the node is a
    diamond crossing and only those moves exist. Without it a crossing at 3-14 degrees
    passes the smoothness rule in every direction and becomes a pair of switches."""
    if len(group) != 4:
        return None
    best = {a: min((b for b in group if b != a), key=lambda b: float(tangents[a] @ tangents[b])) for a in group}
    limit = math.cos(math.radians(straight_deg))
    if all(best[best[a]] == a and float(tangents[a] @ tangents[best[a]]) <= limit for a in group):
        return best
    return None


def main(args: list[str] | None = None) -> int:
    """``python -m rcas_common.track_map MAP [--ids]``: what a map file loads to."""
    import argparse

    parser = argparse.ArgumentParser(description='Load a track map and say what it holds.')
    parser.add_argument('map', type=Path)
    parser.add_argument('--ids', action='store_true', help='list every track id with its length')
    ns = parser.parse_args(args)
    try:
        m = TrackMap.from_geojson_file(ns.map)
    except TrackMapError as exc:
        print(f'error: {exc}')
        return 1
    print(f'{ns.map}: {m.report}; digest {m.digest}')
    if ns.ids:
        for tid in sorted(m.tracks):
            heights = 'heights' if m.tracks[tid].altitude is not None else 'no heights'
            print(f'  {tid}\t{m.tracks[tid].length_m:.1f} m\t{heights}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
