// The atmosphere along a vertical beam (lidar/model/atmosphere.hpp).
//
// U.S. Standard Atmosphere 1976 below 86 km (NOAA/NASA/USAF, NASA-TM-X-74335): seven
// layers in geopotential height H, each with a constant lapse rate L_b from its base H_b:
//     T = T_b + L_b (H - H_b),
//     p = p_b (T_b/T)^(G/L_b)            (L_b != 0),
//     p = p_b exp(-G (H - H_b)/T_b)      (L_b = 0),      G = g0 M/R* (K/m),
// H = r0 z/(r0 + z) for the geometric altitude z, r0 = 6356766 m. Constants as in the
// standard: g0 = 9.80665 m/s^2, M = 0.0289644 kg/mol, R* = 8.31432 J/(mol K) (the 1976
// value: the tabulated pressures follow from it; the CODATA 2014 value 8.3144598 would
// raise them by 2.4e-5 at 11 km to 2.1e-4 at 86 km). Number density N = p/(k_B T) with the
// SI k_B = 1.380649e-23 J/K (the standard's own 1.380622e-23 differs by 2e-5).
//
// Molecular column in geometric height. With w(H) = dz/dH = (1 - H/r0)^-2 the column is
// integral N w dH. Within a layer N T^k has the antiderivative -N T^(k+1)/(G - k L), so
// repeated integration by parts gives, with A_0 = N and A_(j+1)' = A_j,
//     integral_H1^H2 N w dH = [Q(H1) - Q(H2)] + R_J,
//     Q(H) = N (T/G) w(H) [1 + 2 e_1 (1 + 3 e_2 (1 + 4 e_3 (1 + ...)))],
//     e_i = T/((G - i L)(r0 - H))  (about 1.3e-3: a scale height over the Earth's radius),
// summed to j = 8: the j-th term is (j + 1)! e_1...e_j of the first, so the remainder R_J,
// of the size of the first omitted term 10! e_1...e_9, is below 1e-17 of the column
// (6e-18 in the 2.8 K/km layer, where G - 9 L = 0.26 G; below 3e-20 elsewhere). This
// is exact to rounding, not an approximation of the geometric height: no "integrate in
// geopotential and convert" error. The column from sea level to each layer base is summed
// once; the optical depth from the station to h is sigma [C(z_s + h) - C(z_s)], with an
// absolute rounding error of a few ulp of the total column, 4e-17 in tau (relative: 3e-12
// at h = 1 m, 6e-9 at h = 1 mm; immaterial for T^2).
//
// Aerosol slabs: alpha_0 [Phi((h - b)/s) - Phi((h - t)/s)] (a boundary layer keeps only
// the upper edge: alpha_0 Phi((t - h)/s)), integrated with the normal CDF's integral
// Psi(x) = x Phi(x) + phi(x), Psi' = Phi, written as x + Psi(-x) for x > 0 so that deep
// inside a layer the column is h minus a small correction (no cancellation).
#include "lidar/model/atmosphere.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <numbers>
#include <string>
#include <utility>

#include "lidar/model/parameters.hpp"
#include "validate.hpp"

namespace lidar::model {
namespace {

constexpr double kG0 = 9.80665;                         // m/s^2
constexpr double kMolarMass = 0.0289644;                // kg/mol
constexpr double kGasConstant = 8.31432;                // J/(mol K), US76
constexpr double kBoltzmann = 1.380649e-23;             // J/K
constexpr double kEarthRadius = 6356766.0;              // m, for geopotential height
constexpr double kG = kG0 * kMolarMass / kGasConstant;  // K/m, hydrostatic constant
constexpr std::size_t kLayers = 7;
constexpr std::array<double, kLayers + 1> kBaseH = {0.0,     11000.0, 20000.0, 32000.0,
                                                    47000.0, 51000.0, 71000.0, 84852.0};
constexpr std::array<double, kLayers> kLapse = {-6.5e-3, 0.0,     1.0e-3, 2.8e-3,
                                                0.0,     -2.8e-3, -2.0e-3};

using detail::require;
using detail::shortest;

struct LayerBase {
    double H;       // geopotential base, m
    double T;       // K
    double p;       // Pa
    double N;       // 1/m^3
    double L;       // K/m
    double column;  // integral of N dz from z = 0 (sea level) to the base, 1/m^2
};

struct State {
    double T, p, N;
};

double geopotential(double z_m) noexcept {
    return kEarthRadius * z_m / (kEarthRadius + z_m);
}

std::size_t layer_of(double H) noexcept {
    std::size_t b = 0;
    while (b + 1 < kLayers && H >= kBaseH[b + 1]) ++b;
    return b;
}

State state_in(const LayerBase& base, double H) noexcept {
    const double T = base.T + base.L * (H - base.H);
    const double p = base.L == 0.0 ? base.p * std::exp(-kG * (H - base.H) / base.T)
                                   : base.p * std::pow(base.T / T, kG / base.L);
    return {T, p, p / (kBoltzmann * T)};
}

// Q(H) of the header comment: integral_H^(layer top) N w dH = Q(H) - Q(top).
double column_potential(double L, const State& s, double H) noexcept {
    const double r = kEarthRadius - H;
    double series = 1.0;
    for (int j = 8; j >= 1; --j) {
        const double e = s.T / ((kG - static_cast<double>(j) * L) * r);
        series = 1.0 + static_cast<double>(j + 1) * e * series;
    }
    const double w = (kEarthRadius / r) * (kEarthRadius / r);
    return s.N * (s.T / kG) * w * series;
}

const std::array<LayerBase, kLayers>& layer_bases() {
    static const std::array<LayerBase, kLayers> bases = [] {
        std::array<LayerBase, kLayers> b{};
        double T = 288.15;
        double p = 101325.0;
        double column = 0.0;
        for (std::size_t i = 0; i < kLayers; ++i) {
            b[i] = LayerBase{kBaseH[i], T, p, p / (kBoltzmann * T), kLapse[i], column};
            const State top = state_in(b[i], kBaseH[i + 1]);
            column += column_potential(b[i].L, State{T, p, b[i].N}, kBaseH[i]) -
                      column_potential(b[i].L, top, kBaseH[i + 1]);
            T = top.T;
            p = top.p;
        }
        return b;
    }();
    return bases;
}

State us76_state(double z_m) noexcept {
    const double H = geopotential(z_m);
    return state_in(layer_bases()[layer_of(H)], H);
}

// Molecular column from sea level to geometric altitude z (negative below sea level).
double molecular_column(double z_m) noexcept {
    const double H = geopotential(z_m);
    const LayerBase& base = layer_bases()[layer_of(H)];
    const State s = state_in(base, H);
    return base.column + column_potential(base.L, State{base.T, base.p, base.N}, base.H) -
           column_potential(base.L, s, H);
}

constexpr double kInvSqrt2 = 0.70710678118654752440;
constexpr double kInvSqrt2Pi = 0.39894228040143267794;

double normal_cdf(double x) noexcept {
    return 0.5 * std::erfc(-x * kInvSqrt2);
}

// Psi(x) = x Phi(x) + phi(x) for x <= 0, where it is small and positive (phi(x) - |x|
// Phi(-|x|), a difference that loses only ~ln(x^2) digits, absolutely negligible).
double psi_nonpositive(double x) noexcept {
    return std::max(0.0, x * normal_cdf(x) + kInvSqrt2Pi * std::exp(-0.5 * x * x));
}

// integral_lo^hi Phi((t - c)/s) dt for lo <= hi; the step function (t > c) when s = 0.
double cdf_column(double lo, double hi, double c, double s) noexcept {
    if (s == 0.0) return std::max(0.0, hi - std::max(lo, c));
    const double a = (lo - c) / s;
    const double b = (hi - c) / s;
    if (a >= 0.0) return (hi - lo) + s * (psi_nonpositive(-b) - psi_nonpositive(-a));
    if (b <= 0.0) return s * (psi_nonpositive(b) - psi_nonpositive(a));
    return (hi - c) + s * (psi_nonpositive(-b) - psi_nonpositive(a));
}

// Phi((h - c)/s); the step (h > c, 1/2 at h = c) when s = 0.
double edge(double h, double c, double s) noexcept {
    if (s == 0.0) return h > c ? 1.0 : (h < c ? 0.0 : 0.5);
    return normal_cdf((h - c) / s);
}

double layer_extinction(const AerosolLayer& l, double h) noexcept {
    const double s = 0.5 * l.edge_m;
    if (l.kind == AerosolLayer::Kind::boundary_layer) {
        return l.extinction_per_m * (1.0 - edge(h, l.top_m, s));
    }
    return l.extinction_per_m * (edge(h, l.base_m, s) - edge(h, l.top_m, s));
}

// integral_0^h of the layer's extinction.
double layer_optical_depth(const AerosolLayer& l, double h) noexcept {
    const double s = 0.5 * l.edge_m;
    if (l.kind == AerosolLayer::Kind::boundary_layer) {
        return l.extinction_per_m * (h - cdf_column(0.0, h, l.top_m, s));
    }
    return l.extinction_per_m * (cdf_column(0.0, h, l.base_m, s) - cdf_column(0.0, h, l.top_m, s));
}

double clamp_height(double h_m) noexcept {
    if (!(h_m > 0.0)) return 0.0;
    return h_m < kMaxHeight_m ? h_m : kMaxHeight_m;
}

constexpr double kBackscatterPerExtinction = 3.0 / (8.0 * std::numbers::pi);  // 1/sr

}  // namespace

StandardAtmosphereState us_standard_atmosphere_1976(double altitude_m) {
    require("altitude", altitude_m, -5000.0, 86000.0);
    const State s = us76_state(altitude_m);
    return {s.T, s.p, s.N};
}

double rayleigh_cross_section_m2(double wavelength_m) {
    require("wavelength", wavelength_m, 0.2e-6, 2.2e-6);
    // Nicolet (1984): sigma = 4.02e-28 / lambda^(4 + x) cm^2, lambda in um,
    // x = 0.389 lambda + 0.09426/lambda - 0.3228 up to 0.55 um, 0.04 above. (The fit is
    // discontinuous at 0.55 um, where x jumps from 0.0625 to 0.04: sigma drops by 1.3 %.)
    const double lambda_um = wavelength_m * 1e6;
    const double x = lambda_um <= 0.55 ? 0.389 * lambda_um + 0.09426 / lambda_um - 0.3228 : 0.04;
    return 4.02e-28 * std::pow(lambda_um, -(4.0 + x)) * 1e-4;  // cm^2 -> m^2
}

Atmosphere::Atmosphere(double wavelength_m, double station_altitude_m,
                       std::vector<AerosolLayer> layers)
    : wavelength_m_(wavelength_m),
      station_m_(station_altitude_m),
      sigma_m2_(0.0),
      layers_(std::move(layers)) {
    require("wavelength", wavelength_m_, 0.2e-6, 2.2e-6);
    require("station_altitude", station_m_, -500.0, 6000.0);
    for (std::size_t i = 0; i < layers_.size(); ++i) {
        const AerosolLayer& l = layers_[i];
        const std::string prefix = "layers[" + std::to_string(i) + "].";
        const auto kind = static_cast<unsigned>(l.kind);
        if (kind > static_cast<unsigned>(AerosolLayer::Kind::cloud)) {
            throw ParameterError(prefix + "kind", static_cast<double>(kind),
                                 "boundary_layer (0), elevated (1) or cloud (2)");
        }
        require(prefix + "top_m", l.top_m, 0.0, 50000.0, true, false);
        if (l.kind == AerosolLayer::Kind::boundary_layer) {
            if (l.base_m != 0.0)
                throw ParameterError(prefix + "base_m", l.base_m, "0 for a boundary layer");
        } else {
            require(prefix + "base_m", l.base_m, 0.0, l.top_m, false, true);
        }
        require(prefix + "edge_m", l.edge_m, 0.0, l.top_m - l.base_m);
        require(prefix + "extinction_per_m", l.extinction_per_m, 0.0, 0.1);
        require(prefix + "lidar_ratio_sr", l.lidar_ratio_sr, 1.0, 200.0);
    }
    sigma_m2_ = rayleigh_cross_section_m2(wavelength_m_);
}

Atmosphere Atmosphere::reference() {
    AerosolLayer boundary;  // 1.5-km boundary layer, 200-m edge, 1e-4 /m, 50 sr
    boundary.kind = AerosolLayer::Kind::boundary_layer;
    boundary.base_m = 0.0;
    boundary.top_m = 1500.0;
    boundary.edge_m = 200.0;
    boundary.extinction_per_m = 1e-4;
    boundary.lidar_ratio_sr = 50.0;
    return Atmosphere(532e-9, 100.0, {boundary});
}

double Atmosphere::molecular_extinction_per_m(double h_m) const noexcept {
    return sigma_m2_ * us76_state(station_m_ + clamp_height(h_m)).N;
}

double Atmosphere::molecular_backscatter_per_m_sr(double h_m) const noexcept {
    return kBackscatterPerExtinction * molecular_extinction_per_m(h_m);
}

double Atmosphere::aerosol_extinction_per_m(double h_m) const noexcept {
    const double h = clamp_height(h_m);
    double alpha = 0.0;
    for (const AerosolLayer& l : layers_) alpha += layer_extinction(l, h);
    return alpha;
}

double Atmosphere::aerosol_backscatter_per_m_sr(double h_m) const noexcept {
    const double h = clamp_height(h_m);
    double beta = 0.0;
    for (const AerosolLayer& l : layers_) beta += layer_extinction(l, h) / l.lidar_ratio_sr;
    return beta;
}

double Atmosphere::extinction_per_m(double h_m) const noexcept {
    return molecular_extinction_per_m(h_m) + aerosol_extinction_per_m(h_m);
}

double Atmosphere::backscatter_per_m_sr(double h_m) const noexcept {
    return molecular_backscatter_per_m_sr(h_m) + aerosol_backscatter_per_m_sr(h_m);
}

double Atmosphere::optical_depth(double h_m) const noexcept {
    const double h = clamp_height(h_m);
    if (h == 0.0) return 0.0;
    double tau = sigma_m2_ * (molecular_column(station_m_ + h) - molecular_column(station_m_));
    for (const AerosolLayer& l : layers_) tau += layer_optical_depth(l, h);
    return std::max(0.0, tau);
}

double Atmosphere::two_way_transmission(double h_m) const noexcept {
    return std::exp(-2.0 * optical_depth(h_m));
}

}  // namespace lidar::model
