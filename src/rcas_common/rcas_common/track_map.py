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

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
from pyproj import CRS, Geod, Transformer

from rcas_common.paths import share_file

_GEOD = Geod(ellps='WGS84')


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

    tracks: int
    length_km: float
    crs: str
    dropped_duplicate_vertices: int

    def __str__(self) -> str:
        return (f'{self.tracks} tracks, {self.length_km:.3f} km, CRS {self.crs}, '
                f'{self.dropped_duplicate_vertices} duplicate vertices dropped')


def default_map_path(name: str = 'depot_straight.geojson') -> Path:
    """Path of a map shipped with this package."""
    return share_file('rcas_common', f'maps/{name}')


def utm_crs_for(lon_deg: float, lat_deg: float) -> CRS:
    """The WGS84 / UTM zone CRS containing a point."""
    zone = int(math.floor((lon_deg + 180.0) / 6.0)) % 60 + 1
    return CRS.from_epsg((32600 if lat_deg >= 0.0 else 32700) + zone)


class TrackMap:
    """Tracks in a metric CRS with projection queries.

    Build it with :meth:`from_geojson_file` or :meth:`from_geojson`.
    """

    def __init__(self, tracks: dict[str, Track], crs: CRS, dropped: int = 0) -> None:
        if not tracks:
            raise TrackMapError('the map has no tracks')
        self.tracks = tracks
        self.crs = crs
        self._to_xy = Transformer.from_crs(CRS.from_epsg(4326), crs, always_xy=True)
        self._to_lonlat = Transformer.from_crs(crs, CRS.from_epsg(4326), always_xy=True)
        self.report = MapReport(
            tracks=len(tracks),
            length_km=sum(t.length_m for t in tracks.values()) / 1000.0,
            crs=f'{crs.name} (EPSG:{crs.to_epsg()})',
            dropped_duplicate_vertices=dropped,
        )
        # Segment arrays of all tracks for a vectorised nearest-segment search.
        starts, ends, s0, owner = [], [], [], []
        self._ids = list(tracks)
        for k, tid in enumerate(self._ids):
            t = tracks[tid]
            starts.append(t.xy[:-1])
            ends.append(t.xy[1:])
            s0.append(t.s[:-1])
            owner.append(np.full(len(t.xy) - 1, k))
        self._a = np.concatenate(starts)
        self._d = np.concatenate(ends) - self._a
        self._len2 = np.einsum('ij,ij->i', self._d, self._d)
        self._s0 = np.concatenate(s0)
        self._owner = np.concatenate(owner)

    # -- loading ---------------------------------------------------------------

    @classmethod
    def from_geojson_file(cls, path: str | Path) -> TrackMap:
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding='utf-8'))
        except OSError as exc:
            raise TrackMapError(f'cannot read map {path}: {exc}') from exc
        except json.JSONDecodeError as exc:
            raise TrackMapError(f'map {path} is not valid JSON: {exc}') from exc
        return cls.from_geojson(data, source=str(path))

    @classmethod
    def from_geojson(cls, data: dict[str, Any], source: str = '<geojson>') -> TrackMap:
        """Load a FeatureCollection of LineStrings ([lon, lat] or [lon, lat, alt])."""
        if not isinstance(data, dict) or data.get('type') != 'FeatureCollection':
            raise TrackMapError(f'{source}: expected a GeoJSON FeatureCollection')
        raw: list[tuple[str, np.ndarray]] = []
        for index, feature in enumerate(data.get('features') or []):
            fid = str(feature.get('id', index)) if isinstance(feature, dict) else str(index)
            geometry = feature.get('geometry') if isinstance(feature, dict) else None
            if not geometry or geometry.get('type') != 'LineString':
                continue  # points, polygons: not tracks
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
            s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
            has_alt = bool(np.all(np.isfinite(alt)))
            if fid in tracks:
                raise TrackMapError(f'{source}: feature id {fid} appears twice')
            azimuth, _, _ = _GEOD.inv(lonlat[:-1, 0], lonlat[:-1, 1], lonlat[1:, 0], lonlat[1:, 1])
            heading = np.mod(np.asarray(azimuth, dtype=float), 360.0)
            tracks[fid] = Track(fid, xy, s, alt if has_alt else None, heading)
        return cls(tracks, crs, dropped)

    # -- coordinates -------------------------------------------------------------

    def to_xy(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        x, y = self._to_xy.transform(lon_deg, lat_deg)
        return float(x), float(y)

    def to_latlon(self, x: float, y: float) -> tuple[float, float]:
        lon, lat = self._to_lonlat.transform(x, y)
        return float(lat), float(lon)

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
        p = np.array([x, y])
        rel = p - self._a
        u = np.clip(np.einsum('ij,ij->i', rel, self._d) / self._len2, 0.0, 1.0)
        foot = self._a + u[:, None] * self._d
        dist2 = np.einsum('ij,ij->i', p - foot, p - foot)
        if track_ids is not None:
            wanted = {self._ids.index(t) for t in track_ids}
            dist2 = np.where(np.isin(self._owner, list(wanted)), dist2, np.inf)
        i = int(np.argmin(dist2))
        d = self._d[i]
        cross = d[0] * rel[i, 1] - d[1] * rel[i, 0]
        dist = math.sqrt(float(dist2[i]))
        return Projection(
            track_id=self._ids[int(self._owner[i])],
            s_m=float(self._s0[i] + u[i] * math.sqrt(self._len2[i])),
            lateral_m=math.copysign(dist, cross) if dist > 0.0 else 0.0,
            distance_m=dist,
        )

    def xy_at(self, track_id: str, s_m: float) -> tuple[float, float, int]:
        """Projected (x, y) at s and the segment index; s is clamped to the track."""
        t = self._track(track_id)
        s = min(max(s_m, 0.0), t.length_m)
        i = int(np.clip(np.searchsorted(t.s, s, side='right') - 1, 0, len(t.s) - 2))
        u = (s - t.s[i]) / (t.s[i + 1] - t.s[i])
        x, y = t.xy[i] + u * (t.xy[i + 1] - t.xy[i])
        return float(x), float(y), i

    def point_at(self, track_id: str, s_m: float) -> TrackPoint:
        """WGS84 position, heading and altitude at s along a track."""
        t = self._track(track_id)
        x, y, i = self.xy_at(track_id, s_m)
        lat, lon = self.to_latlon(x, y)
        heading = float(t.heading[i])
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


def heading_difference_deg(a: float, b: float) -> float:
    """Smallest absolute angle between two headings, in [0, 180]."""
    return abs((a - b + 180.0) % 360.0 - 180.0)
