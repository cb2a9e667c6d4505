// Plane geometry of disks, written for accuracy at extreme size ratios (a blur annulus a
// millionth of the core, or the reverse). Private to lidar::model; templated on the
// floating type so that the same code runs in double and, for validation, long double.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

namespace lidar::model::detail {

template <class Real>
inline constexpr Real kPi = std::numbers::pi_v<Real>;

/// u - sin(u) for u in [0, 2 pi], without the cancellation of the direct form for small u.
template <class Real>
Real u_minus_sin_u(Real u) {
    if (u < Real(0.5)) {
        // Taylor series u^3/3! - u^5/5! + ...; seven terms leave a relative error below
        // 1e-19 for u < 0.5.
        const Real u2 = u * u;
        Real term = u * u2 / Real(6);
        Real sum = term;
        for (int k = 2; k <= 7; ++k) {
            term *= -u2 / Real((2 * k) * (2 * k + 1));
            sum += term;
        }
        return sum;
    }
    return u - std::sin(u);
}

/// Area of the circular segment of a disk of radius r cut by a chord of half-length h at
/// signed distance x from the centre (h^2 + x^2 = r^2): r^2 (u - sin u)/2 with the
/// half-angle u/2 = atan2(h, x). Small segments use the series of u - sin u; larger ones
/// use sin u = 2 h x / r^2, which is exact here and saves a sine (cancellation at most a
/// factor 23, at u = 0.5).
template <class Real>
Real segment_area(Real r, Real h, Real x) {
    const Real half_u = std::atan2(h, x);
    if (half_u < Real(0.25)) return Real(0.5) * r * r * u_minus_sin_u(Real(2) * half_u);
    return r * r * half_u - h * x;
}

/// Area of the intersection of two disks of radii r1, r2 whose centres are d apart.
/// Exact for disjoint and nested disks; in between it is the sum of two circular
/// segments, each computed from its half-angle with u - sin(u) so that a segment that is
/// a tiny fraction of its disk keeps full relative precision.
template <class Real>
Real lens_area(Real r1, Real r2, Real d) {
    if (r1 <= Real(0) || r2 <= Real(0)) return Real(0);
    if (d >= r1 + r2) return Real(0);
    const Real r_min = std::min(r1, r2);
    if (d <= std::abs(r1 - r2)) return kPi<Real> * r_min * r_min;
    // Half-chord from Heron's formula; each factor is a sum or difference of inputs.
    const Real p = (r1 + r2 + d) * (r2 - r1 + d) * (r1 - r2 + d) * (r1 + r2 - d);
    const Real h = std::sqrt(std::max(p, Real(0))) / (Real(2) * d);
    // Signed distances from each centre to the chord, towards the other centre.
    const Real x1 = (d * d + (r1 - r2) * (r1 + r2)) / (Real(2) * d);
    const Real x2 = (d * d + (r2 - r1) * (r2 + r1)) / (Real(2) * d);
    const Real area = segment_area(r1, h, x1) + segment_area(r2, h, x2);
    return std::clamp(area, Real(0), kPi<Real> * r_min * r_min);
}

template <class Real>
struct Disk {
    Real x;
    Real y;
    Real r;
};

/// Area of the intersection of up to four disks, by Green's theorem over the arcs of
/// each circle that lie inside all the other disks. Handles nested, tangent, disjoint
/// and coincident disks. Used where three circles meet (acceptance cone); the two-disk
/// case has lens_area.
template <class Real, std::size_t N>
Real disks_intersection_area(const std::array<Disk<Real>, N>& in) {
    static_assert(N >= 1 && N <= 4);
    // Work relative to the centre of the smallest disk, for precision.
    std::size_t smallest = 0;
    for (std::size_t i = 0; i < N; ++i) {
        if (in[i].r <= Real(0)) return Real(0);
        if (in[i].r < in[smallest].r) smallest = i;
    }
    std::array<Disk<Real>, N> c{};
    for (std::size_t i = 0; i < N; ++i) {
        c[i] = {in[i].x - in[smallest].x, in[i].y - in[smallest].y, in[i].r};
    }
    const auto same = [&](std::size_t i, std::size_t j) {
        return c[i].x == c[j].x && c[i].y == c[j].y && c[i].r == c[j].r;
    };
    Real area = 0;
    for (std::size_t i = 0; i < N; ++i) {
        bool duplicate = false;
        for (std::size_t j = 0; j < i; ++j) duplicate = duplicate || same(i, j);
        if (duplicate) continue;
        std::array<Real, 2 * N> angle{};
        std::size_t n_angles = 0;
        bool outside = false;
        for (std::size_t j = 0; j < N && !outside; ++j) {
            if (j == i || same(i, j)) continue;
            const Real dx = c[j].x - c[i].x;
            const Real dy = c[j].y - c[i].y;
            const Real d = std::hypot(dx, dy);
            if (d >= c[i].r + c[j].r) return Real(0);  // two disjoint disks: empty
            if (d <= c[j].r - c[i].r) continue;        // circle i inside disk j
            if (d <= c[i].r - c[j].r) {                // disk j inside disk i
                outside = true;
                continue;
            }
            const Real base = std::atan2(dy, dx);
            const Real cos_half = (d * d + (c[i].r - c[j].r) * (c[i].r + c[j].r)) /
                                  (Real(2) * d * c[i].r);
            const Real half = std::acos(std::clamp(cos_half, Real(-1), Real(1)));
            angle[n_angles++] = base - half;
            angle[n_angles++] = base + half;
        }
        if (outside) continue;
        const Real r = c[i].r;
        if (n_angles == 0) {
            area += kPi<Real> * r * r;  // circle i lies inside every other disk
            continue;
        }
        for (std::size_t k = 0; k < n_angles; ++k) {
            angle[k] = std::remainder(angle[k], Real(2) * kPi<Real>);
        }
        std::sort(angle.begin(), angle.begin() + static_cast<std::ptrdiff_t>(n_angles));
        for (std::size_t k = 0; k < n_angles; ++k) {
            const Real t1 = angle[k];
            const Real t2 = (k + 1 < n_angles) ? angle[k + 1] : angle[0] + Real(2) * kPi<Real>;
            if (!(t2 > t1)) continue;
            const Real tm = Real(0.5) * (t1 + t2);
            const Real px = c[i].x + r * std::cos(tm);
            const Real py = c[i].y + r * std::sin(tm);
            bool inside_all = true;
            for (std::size_t j = 0; j < N && inside_all; ++j) {
                if (j == i || same(i, j)) continue;
                const Real ex = px - c[j].x;
                const Real ey = py - c[j].y;
                inside_all = ex * ex + ey * ey <= c[j].r * c[j].r;
            }
            if (!inside_all) continue;
            area += Real(0.5) * (r * r * (t2 - t1) + r * c[i].x * (std::sin(t2) - std::sin(t1)) -
                                 r * c[i].y * (std::cos(t2) - std::cos(t1)));
        }
    }
    Real cap = kPi<Real> * c[smallest].r * c[smallest].r;
    return std::clamp(area, Real(0), cap);
}

}  // namespace lidar::model::detail
