// Verified Chebyshev interpolation of eta over dense altitude grids (grid_interpolation.hpp).

#include "grid_interpolation.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <utility>

namespace lidar::model::detail {
namespace {

constexpr double kPi = 3.141592653589793238462643383279502884;
constexpr std::size_t kFirstDegree = 4;
constexpr std::size_t kLastDegree = 64;
// A stretch with fewer grid altitudes than this is evaluated point by point: its first
// nodes (17 before most stretches settle) would save too little of it.
constexpr std::size_t kShortestStretch = 32;

double lebesgue_bound(std::size_t degree) {
    return 1.0 + (2.0 / kPi) * std::log(static_cast<double>(degree) + 1.0);
}

// Samples of eta at the Chebyshev points x_k = cos(k pi / n), k = 0 .. n, of [u_lo, u_hi].
struct Samples {
    double u_lo = 0.0;
    double u_hi = 0.0;
    std::vector<double> x;
    std::vector<double> eta;
    double worst_error = 0.0;  // largest node error estimate
    std::uint64_t evaluations = 0;
    bool cone = false;
    bool usable = true;  // every node converged by quadrature (no closed form, no failure)
    bool all_closed = true;  // every node a closed form (full capture, nothing captured)
    std::vector<unsigned char> kinds;  // per node: 1 if it could be interpolated

    [[nodiscard]] double u_of(double xk) const { return 0.5 * (u_lo + u_hi) + 0.5 * (u_hi - u_lo) * xk; }
    [[nodiscard]] double x_of(double u) const {
        return u_hi > u_lo ? (2.0 * u - u_lo - u_hi) / (u_hi - u_lo) : 0.0;
    }

    void add(double xk, const EfficiencyResult& r) {
        x.push_back(xk);
        eta.push_back(r.eta);
        worst_error = std::max(worst_error, r.error_estimate);
        evaluations += r.evaluations;
        cone = cone || r.cone_applied;
        const bool smooth = r.converged && r.path != Path::closed_form && r.path != Path::interpolated;
        kinds.push_back(smooth ? 1 : 0);
        all_closed = all_closed && r.path == Path::closed_form;
        usable = usable && smooth;
    }

    // The barycentric interpolant of degree n through the stored samples order[0 .. n],
    // order[k] being the one taken at x_k = cos(k pi / n).
    [[nodiscard]] double interpolate(double at_x, std::size_t n, const std::vector<std::size_t>& order) const {
        double num = 0.0;
        double den = 0.0;
        for (std::size_t k = 0; k <= n; ++k) {
            const std::size_t i = order[k];
            const double d = at_x - x[i];
            if (d == 0.0) return eta[i];
            double w = (k % 2 == 0) ? 1.0 : -1.0;
            if (k == 0 || k == n) w *= 0.5;
            num += w * eta[i] / d;
            den += w / d;
        }
        return num / den;
    }
};

// The coefficients of sum_j c_j T_j(x) through the degree-n samples (x_k = cos(k pi / n)):
// c_j = (2/n) sum_k'' f_k cos(j k pi / n), the end terms (k = 0, n) halved, and c_0, c_n
// halved once more. The same polynomial as the barycentric form, evaluated without a
// division per node.
std::vector<double> chebyshev_coefficients(const Samples& s, std::size_t n,
                                           const std::vector<std::size_t>& order) {
    std::vector<double> cosine(2 * n);
    for (std::size_t m = 0; m < 2 * n; ++m)
        cosine[m] = std::cos(kPi * static_cast<double>(m) / static_cast<double>(n));
    std::vector<double> c(n + 1, 0.0);
    for (std::size_t j = 0; j <= n; ++j) {
        double sum = 0.0;
        for (std::size_t k = 0; k <= n; ++k) {
            const double f = s.eta[order[k]] * ((k == 0 || k == n) ? 0.5 : 1.0);
            sum += f * cosine[(j * k) % (2 * n)];
        }
        c[j] = (2.0 / static_cast<double>(n)) * sum * ((j == 0 || j == n) ? 0.5 : 1.0);
    }
    return c;
}

// sum_j c_j T_j(x) by Clenshaw's recurrence, stable on [-1, 1].
double clenshaw(const std::vector<double>& c, double x) {
    double b1 = 0.0;
    double b2 = 0.0;
    for (std::size_t j = c.size() - 1; j >= 1; --j) {
        const double b0 = c[j] + 2.0 * x * b1 - b2;
        b2 = b1;
        b1 = b0;
    }
    return c[0] + x * b1 - b2;
}

class GridInterpolator {
  public:
    GridInterpolator(std::span<const double> z, double tolerance, const EvaluateAt& evaluate)
        : z_(z), tol_(tolerance), evaluate_(evaluate), out_(z.size()), order_(z.size()) {
        std::iota(order_.begin(), order_.end(), std::size_t{0});
        // Ascending u = 1/z: descending z.
        std::stable_sort(order_.begin(), order_.end(),
                         [&](std::size_t a, std::size_t b) { return z_[a] > z_[b]; });
    }

    std::vector<EfficiencyResult> run() && {
        // A work list rather than recursion: a grid of any size and shape cannot exhaust a
        // (worker thread's) stack.
        std::vector<std::pair<std::size_t, std::size_t>> work{{0, order_.size()}};
        while (!work.empty()) {
            const auto [begin, end] = work.back();
            work.pop_back();
            if (const std::size_t cut = stretch(begin, end); cut != 0) {
                work.emplace_back(cut, end);
                work.emplace_back(begin, cut);
            }
        }
        return std::move(out_);
    }

  private:
    [[nodiscard]] double u(std::size_t sorted) const { return 1.0 / z_[order_[sorted]]; }

    void direct(std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) out_[order_[i]] = evaluate_(z_[order_[i]], false);
    }

    // Grid altitudes order_[begin, end): interpolated or evaluated directly (returns 0), or
    // to be cut in two at the returned index.
    std::size_t stretch(std::size_t begin, std::size_t end) {
        const std::size_t count = end - begin;
        if (count < kShortestStretch || !(u(end - 1) > u(begin))) {
            direct(begin, end);
            return 0;
        }
        Samples s;
        s.u_lo = u(begin);
        s.u_hi = u(end - 1);
        // order[k]: which stored sample is the k-th Chebyshev point of the current degree.
        std::vector<std::size_t> order;
        for (std::size_t k = 0; k <= kFirstDegree; ++k) {
            const double xk = std::cos(kPi * static_cast<double>(k) / static_cast<double>(kFirstDegree));
            s.add(xk, evaluate_(1.0 / s.u_of(xk), true));
            order.push_back(k);
        }
        std::size_t n = kFirstDegree;
        double previous = 0.0;  // the discrepancy one degree down, 0 before it is known
        double split_u = std::sqrt(s.u_lo * s.u_hi);  // geometric: octaves of z
        if (s.all_closed) {
            // Closed forms cost next to nothing: no interpolant could save anything here.
            direct(begin, end);
            return 0;
        }
        if (!s.usable) split_u = change_of_kind(s, split_u);
        while (s.usable) {
            const std::size_t next = 2 * n;
            if (count <= next) break;  // the next set would cost about what the grid does
            // The new points of degree 2n (odd k), and the old interpolant's miss there.
            double discrepancy = 0.0;
            double worst_u = split_u;
            std::vector<std::size_t> finer(next + 1);
            for (std::size_t k = 0; k <= next; ++k) {
                if (k % 2 == 0) {
                    finer[k] = order[k / 2];
                    continue;
                }
                const double xk = std::cos(kPi * static_cast<double>(k) / static_cast<double>(next));
                const EfficiencyResult r = evaluate_(1.0 / s.u_of(xk), true);
                s.add(xk, r);
                finer[k] = s.x.size() - 1;
                const double miss = std::abs(s.interpolate(xk, n, order) - r.eta);
                if (miss > discrepancy) {
                    discrepancy = miss;
                    worst_u = s.u_of(xk);
                }
            }
            order = std::move(finer);
            n = next;
            if (!s.usable) {
                split_u = change_of_kind(s, split_u);
                break;
            }
            const double error = lebesgue_bound(n) * s.worst_error + discrepancy;
            if (discrepancy <= 0.5 * tol_ && error <= tol_) {
                accept(begin, end, s, n, order, error);
                return 0;
            }
            // Where the interpolant misses most is where eta is least smooth (a kink):
            // halving there leaves it at the end of a stretch.
            split_u = worst_u;
            // Geometric convergence squares the miss with each doubling at best; one that
            // cannot reach the tolerance at the next degree is given up now.
            const bool hopeless = previous > 0.0 && discrepancy * (discrepancy / previous) > 0.5 * tol_;
            if (n >= kLastDegree || hopeless) break;
            previous = discrepancy;
        }
        if (count >= 2 * kShortestStretch) {
            // Both parts keep at least their end altitude. A cut that would leave fewer
            // than an eighth of the altitudes on one side is made at the middle altitude
            // instead: the parts shrink geometrically, so a kink is still closed in on, but
            // no run of thin slices can make the work grow with the grid's size.
            const auto first = order_.begin() + static_cast<std::ptrdiff_t>(begin);
            const auto last = order_.begin() + static_cast<std::ptrdiff_t>(end);
            std::size_t cut = begin + static_cast<std::size_t>(
                std::upper_bound(first, last, split_u,
                                 [&](double v, std::size_t i) { return v < 1.0 / z_[i]; }) -
                first);
            cut = std::clamp(cut, begin + 1, end - 1);
            if (std::min(cut - begin, end - cut) < count / 8) cut = begin + count / 2;
            return cut;
        }
        direct(begin, end);
        return 0;
    }

    // Where the nodes change from quadrature to closed form (full capture, no capture) or
    // back: the edge of such a stretch is a kink of eta, and the stretch itself is cheap.
    // Nodes sorted by x, i.e. by u; the first change found is the one at the largest u.
    static double change_of_kind(const Samples& s, double fallback) {
        std::vector<std::size_t> by_x(s.x.size());
        std::iota(by_x.begin(), by_x.end(), std::size_t{0});
        std::sort(by_x.begin(), by_x.end(), [&](std::size_t a, std::size_t b) { return s.x[a] > s.x[b]; });
        for (std::size_t k = 0; k + 1 < by_x.size(); ++k) {
            const std::size_t a = by_x[k];
            const std::size_t b = by_x[k + 1];
            if (s.kinds[a] != s.kinds[b]) return 0.5 * (s.u_of(s.x[a]) + s.u_of(s.x[b]));
        }
        return fallback;
    }

    void accept(std::size_t begin, std::size_t end, const Samples& s, std::size_t n,
                const std::vector<std::size_t>& order, double error) {
        const std::size_t count = end - begin;
        const std::uint64_t spent = s.evaluations;
        const std::uint64_t share = spent / count;
        std::uint64_t rest = spent % count;
        const std::vector<double> c = chebyshev_coefficients(s, n, order);
        for (std::size_t i = begin; i < end; ++i) {
            EfficiencyResult r;
            r.eta = std::clamp(clenshaw(c, s.x_of(u(i))), 0.0, 1.0);
            r.error_estimate = error;
            r.path = Path::interpolated;
            r.cone_applied = s.cone;
            r.converged = error <= tol_;
            const std::uint64_t mine = share + (rest > 0 ? 1 : 0);
            if (rest > 0) --rest;
            r.evaluations = static_cast<std::uint32_t>(std::min<std::uint64_t>(mine, UINT32_MAX));
            out_[order_[i]] = r;
        }
    }

    std::span<const double> z_;
    double tol_;
    const EvaluateAt& evaluate_;
    std::vector<EfficiencyResult> out_;
    std::vector<std::size_t> order_;
};

}  // namespace

std::vector<EfficiencyResult> interpolate_grid(std::span<const double> z_m, double tolerance,
                                               const EvaluateAt& evaluate) {
    if (z_m.size() < kInterpolateFrom) {
        std::vector<EfficiencyResult> out;
        out.reserve(z_m.size());
        for (const double z : z_m) out.push_back(evaluate(z, false));
        return out;
    }
    return GridInterpolator(z_m, tolerance, evaluate).run();
}

}  // namespace lidar::model::detail
