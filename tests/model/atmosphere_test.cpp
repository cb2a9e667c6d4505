// Tests of the atmosphere (lidar/model/atmosphere.hpp): US Standard Atmosphere 1976
// against its tables, Nicolet's Rayleigh cross-section, the aerosol slab shapes, the
// closed-form optical depths against quadrature of the extinction, and validation.
//
// Tolerances, and why:
// - US76 temperatures at layer bases are exact sums of lapse-rate steps: 1e-9 K.
// - US76 pressures: the tables print 7 significant digits at the layer bases (NASA-TM-X-
//   74335: 22632.06, 5474.889, 868.0187, 110.9063, 66.93887, 3.956420 Pa) and 5
//   at round geometric altitudes; we allow 2e-7 relative at the bases (the printed digit)
//   and 1e-5 at 5 km (half a unit of the fifth digit).
// - Sea-level number density 2.5470e25 m^-3 (table) to 1e-4: our k_B is the SI value,
//   2e-5 above the standard's 1.380622e-23.
// - Optical depths: the closed forms against adaptive Gauss-Kronrod quadrature of the
//   extinction, split at every kink (US76 layer boundaries, sharp layer edges), to 1e-10
//   relative (the quadrature reaches 1e-14; the closed forms lose a few ulp of the whole
//   column to the difference C(z_s + h) - C(z_s): 3e-12 of tau at h = 1 m, the shortest
//   height tested).
#include "lidar/model/atmosphere.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

#include <algorithm>
#include <boost/math/quadrature/gauss_kronrod.hpp>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "lidar/model/parameters.hpp"

namespace lidar::model {
namespace {

using test::expect_rejects;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kEarthRadius = 6356766.0;

// Geometric altitude of a geopotential height (US76 Eq. 18 inverted).
double geometric_of_geopotential(double H) {
    return kEarthRadius * H / (kEarthRadius - H);
}

// integral_0^h f dt by adaptive Gauss-Kronrod (61 points), split at `breaks`.
double quadrature(const std::function<double(double)>& f, double h, std::vector<double> breaks) {
    breaks.push_back(0.0);
    breaks.push_back(h);
    std::sort(breaks.begin(), breaks.end());
    double total = 0.0;
    for (std::size_t i = 0; i + 1 < breaks.size(); ++i) {
        const double a = std::max(0.0, breaks[i]);
        const double b = std::min(h, breaks[i + 1]);
        if (!(b > a)) continue;
        total += boost::math::quadrature::gauss_kronrod<double, 61>::integrate(f, a, b, 12, 1e-15);
    }
    return total;
}

// Heights above a station of the US76 layer boundaries (kinks of N(h)).
std::vector<double> us76_breaks(double station_m) {
    std::vector<double> out;
    for (double H : {11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0}) {
        out.push_back(geometric_of_geopotential(H) - station_m);
    }
    return out;
}

// ---------------------------------------------------------------------------------------
// U.S. Standard Atmosphere 1976

TEST(Atmosphere, Us76MatchesTheTablesAtTheLayerBases) {
    struct Row {
        double H_m, T_K, p_Pa;
    };
    const Row rows[] = {
        {0.0, 288.15, 101325.0},     {11000.0, 216.65, 22632.06}, {20000.0, 216.65, 5474.889},
        {32000.0, 228.65, 868.0187}, {47000.0, 270.65, 110.9063}, {51000.0, 270.65, 66.93887},
        {71000.0, 214.65, 3.956420},
    };
    for (const Row& r : rows) {
        const double z = geometric_of_geopotential(r.H_m);
        const StandardAtmosphereState s = us_standard_atmosphere_1976(z);
        EXPECT_NEAR(s.temperature_K, r.T_K, 1e-9) << "H = " << r.H_m;
        EXPECT_NEAR(s.pressure_Pa / r.p_Pa, 1.0, 2e-7) << "H = " << r.H_m << ": " << s.pressure_Pa;
        EXPECT_DOUBLE_EQ(s.number_density_per_m3, s.pressure_Pa / (1.380649e-23 * s.temperature_K));
    }
    // The top of the model: 86 km geometric is 84.852 km geopotential, 186.946 K (the
    // table's 186.87 K is the kinetic temperature, after the molecular-weight correction
    // US76 applies above 80 km and this model does not).
    EXPECT_NEAR(us_standard_atmosphere_1976(86000.0).temperature_K, 186.946, 2e-3);
}

TEST(Atmosphere, Us76MatchesTheTablesAtGeometricAltitudes) {
    // Geometric-altitude table (5 significant digits in pressure).
    const StandardAtmosphereState s5 = us_standard_atmosphere_1976(5000.0);
    EXPECT_NEAR(s5.temperature_K, 255.676, 5e-4);
    EXPECT_NEAR(s5.pressure_Pa / 54048.0, 1.0, 1e-5);
    const StandardAtmosphereState s0 = us_standard_atmosphere_1976(0.0);
    EXPECT_EQ(s0.temperature_K, 288.15);
    EXPECT_EQ(s0.pressure_Pa, 101325.0);
    EXPECT_NEAR(s0.number_density_per_m3 / 2.5470e25, 1.0, 1e-4);
    const StandardAtmosphereState s_low = us_standard_atmosphere_1976(-1000.0);
    EXPECT_NEAR(s_low.temperature_K, 294.651, 1e-3);
    EXPECT_NEAR(s_low.pressure_Pa / 1.1393e5, 1.0, 1e-4);
    // 11 km geometric lies 19 m above the tropopause's geopotential 11 km: still in the
    // troposphere, 216.774 K, 22700 Pa.
    const StandardAtmosphereState s11 = us_standard_atmosphere_1976(11000.0);
    EXPECT_NEAR(s11.temperature_K, 216.774, 1e-3);
    EXPECT_NEAR(s11.pressure_Pa / 22700.0, 1.0, 1e-4);
}

TEST(Atmosphere, Us76IsContinuousAcrossLayerBases) {
    for (double H : {11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0}) {
        const double z = geometric_of_geopotential(H);
        const auto below = us_standard_atmosphere_1976(std::nextafter(z, 0.0));
        const auto above = us_standard_atmosphere_1976(z);
        EXPECT_NEAR(below.temperature_K / above.temperature_K, 1.0, 1e-12) << "H = " << H;
        EXPECT_NEAR(below.pressure_Pa / above.pressure_Pa, 1.0, 1e-12) << "H = " << H;
    }
}

TEST(Atmosphere, Us76RejectsAltitudesOutsideItsRange) {
    for (double bad : {-5000.1, 86000.1, kNaN, std::numeric_limits<double>::infinity()}) {
        expect_rejects("altitude", [&] { (void)us_standard_atmosphere_1976(bad); });
    }
    EXPECT_NO_THROW((void)us_standard_atmosphere_1976(-5000.0));
    EXPECT_NO_THROW((void)us_standard_atmosphere_1976(86000.0));
}

// ---------------------------------------------------------------------------------------
// Rayleigh scattering

TEST(Atmosphere, RayleighCrossSectionOfNicolet) {
    // 532 nm: x = 0.389*0.532 + 0.09426/0.532 - 0.3228 = 0.0613278; 4.02e-28/0.532^4.0613
    // cm^2 = 5.2170e-31 m^2. Above 0.55 um x = 0.04: 4.4995e-31 m^2 just above 550 nm.
    EXPECT_NEAR(rayleigh_cross_section_m2(532e-9) / 5.2170e-31, 1.0, 1e-4);
    EXPECT_NEAR(rayleigh_cross_section_m2(550.001e-9) / 4.4995e-31, 1.0, 1e-4);
    // At 0.55 um itself the short-wave branch applies (x = 0.0625): the fit jumps by 1.3 %.
    EXPECT_NEAR(rayleigh_cross_section_m2(550e-9) / rayleigh_cross_section_m2(550.000001e-9),
                std::pow(0.55, -0.389 * 0.55 - 0.09426 / 0.55 + 0.3228 + 0.04), 1e-6);
    // The long-wave branch is the power law lambda^-4.04.
    EXPECT_NEAR(rayleigh_cross_section_m2(1.2e-6) / rayleigh_cross_section_m2(0.6e-6),
                std::pow(2.0, -4.04), 1e-12);
    expect_rejects("wavelength", [] { (void)rayleigh_cross_section_m2(0.19e-6); });
    expect_rejects("wavelength", [] { (void)rayleigh_cross_section_m2(2.3e-6); });
    expect_rejects("wavelength", [] { (void)rayleigh_cross_section_m2(kNaN); });
}

// Nicolet's fit against the cross-section from first principles,
//     sigma = 24 pi^3 (n^2 - 1)^2 / (lambda^4 N_s^2 (n^2 + 2)^2) F_K,
// with the refractive index of standard air (Peck and Reeder 1972: 15 C, 101325 Pa) at its
// own density N_s and the King factor of Bates (1984) for N2, O2, Ar and CO2. Bucholtz
// (1995) tabulates these values (5.167e-31 m^2 at 532 nm). Nicolet's fit stays within
// 1.2 % of them from 0.3 to 1.5 um; 1.5 % is allowed.
TEST(Atmosphere, RayleighCrossSectionAgreesWithTheRefractiveIndexFormula) {
    const auto reference = [](double lambda_um) {
        const double s2 = 1.0 / (lambda_um * lambda_um);
        const double n =
            1.0 + (8060.51 + 2480990.0 / (132.274 - s2) + 17455.7 / (39.32957 - s2)) * 1e-8;
        const double N_s = 101325.0 / (1.380649e-23 * 288.15);
        const double f_n2 = 1.034 + 3.17e-4 * s2;
        const double f_o2 = 1.096 + 1.385e-3 * s2 + 1.448e-4 * s2 * s2;
        const double king = (78.084 * f_n2 + 20.946 * f_o2 + 0.934 + 0.036 * 1.15) / 100.0;
        const double lambda = lambda_um * 1e-6;
        const double n2 = n * n;
        return 24.0 * std::pow(std::numbers::pi, 3) * (n2 - 1.0) * (n2 - 1.0) /
               (std::pow(lambda, 4) * N_s * N_s * (n2 + 2.0) * (n2 + 2.0)) * king;
    };
    for (double um : {0.3, 0.355, 0.4, 0.45, 0.5, 0.532, 0.55, 0.6, 0.7, 0.8, 1.0, 1.064, 1.5}) {
        EXPECT_NEAR(rayleigh_cross_section_m2(um * 1e-6) / reference(um), 1.0, 0.015)
            << um << " um";
    }
    EXPECT_NEAR(reference(0.532) / 5.167e-31, 1.0, 1e-3);
}

TEST(Atmosphere, SeaLevelMolecularScatteringAt532nm) {
    const Atmosphere clear(532e-9, 0.0, {});
    const double alpha = clear.molecular_extinction_per_m(0.0);
    const double beta = clear.molecular_backscatter_per_m_sr(0.0);
    // sigma N = 5.217e-31 * 2.5469e25 = 1.3287e-5 /m; beta = alpha 3/(8 pi) = 1.586e-6.
    EXPECT_NEAR(alpha / 1.3287e-5, 1.0, 2e-4);
    EXPECT_NEAR(beta / 1.586e-6, 1.0, 5e-4);
    EXPECT_DOUBLE_EQ(beta, alpha * 3.0 / (8.0 * std::numbers::pi));
    EXPECT_EQ(clear.aerosol_extinction_per_m(100.0), 0.0);
    EXPECT_EQ(clear.extinction_per_m(100.0), clear.molecular_extinction_per_m(100.0));
    EXPECT_EQ(clear.backscatter_per_m_sr(100.0), clear.molecular_backscatter_per_m_sr(100.0));
    // The station altitude shifts the profile: h above a station at 1 km is z = 1 km + h.
    const Atmosphere high(532e-9, 1000.0, {});
    EXPECT_DOUBLE_EQ(high.molecular_extinction_per_m(500.0),
                     clear.molecular_extinction_per_m(1500.0));
}

// ---------------------------------------------------------------------------------------
// Optical depth

TEST(Atmosphere, MolecularOpticalDepthMatchesQuadrature) {
    for (double station : {-500.0, 100.0, 6000.0}) {
        const Atmosphere atm(532e-9, station, {});
        const auto alpha = [&](double h) { return atm.molecular_extinction_per_m(h); };
        for (double h : {1.0, 10.0, 1000.0, 10000.0, 20000.0, 30000.0, 50000.0, 80000.0}) {
            const double closed = atm.optical_depth(h);
            const double quad = quadrature(alpha, h, us76_breaks(station));
            EXPECT_NEAR(closed / quad, 1.0, 1e-10) << "station " << station << ", h = " << h;
        }
    }
}

// The geometric-height factor dz/dH = (1 - H/r0)^-2 matters: integrating N over geopotential
// height alone would be 0.27 % short at 20 km. The closed form includes it.
TEST(Atmosphere, MolecularOpticalDepthIsInGeometricHeight) {
    const Atmosphere atm(532e-9, 0.0, {});
    const double h = geometric_of_geopotential(20000.0);
    const double sigma = rayleigh_cross_section_m2(532e-9);
    const auto alpha_geopotential = [&](double H) {
        return sigma *
               us_standard_atmosphere_1976(geometric_of_geopotential(H)).number_density_per_m3;
    };
    const double tau_geopotential = quadrature(alpha_geopotential, 20000.0, {11000.0});
    EXPECT_GT(atm.optical_depth(h) / tau_geopotential - 1.0, 1e-3);
    EXPECT_LT(atm.optical_depth(h) / tau_geopotential - 1.0, 5e-3);
}

// Whole-column molecular optical depth at 532 nm: the hydrostatic column p0 N_A/(M g0) =
// 2.148e29 /m^2 times sigma is 0.1121; the geometric factor (1 + ~2 H/r0) adds 0.27 %, the
// 1e-5 of the column above 80 km is missing. The literature gives 0.11-0.12 at 532 nm,
// depending on the cross-section used.
TEST(Atmosphere, TotalMolecularOpticalDepthAt532nm) {
    const Atmosphere atm(532e-9, 0.0, {});
    const double column = 101325.0 * 6.02214076e23 / (0.0289644 * 9.80665);
    const double tau_hydrostatic = rayleigh_cross_section_m2(532e-9) * column;
    const double tau = atm.optical_depth(kMaxHeight_m);
    EXPECT_NEAR(tau, 0.1124, 0.0005);
    EXPECT_GT(tau / tau_hydrostatic, 1.0);  // the geometric factor adds, the top cut removes
    EXPECT_LT(tau / tau_hydrostatic, 1.0 + 4e-3);
}

// ---------------------------------------------------------------------------------------
// Aerosol layers

AerosolLayer layer(AerosolLayer::Kind kind, double base, double top, double edge, double alpha,
                   double ratio = 40.0) {
    AerosolLayer l;
    l.kind = kind;
    l.base_m = base;
    l.top_m = top;
    l.edge_m = edge;
    l.extinction_per_m = alpha;
    l.lidar_ratio_sr = ratio;
    return l;
}

TEST(Atmosphere, AerosolLayerShapes) {
    using K = AerosolLayer::Kind;
    const double a0 = 2e-4;
    const Atmosphere atm(532e-9, 0.0,
                         {layer(K::elevated, 2000.0, 4000.0, 200.0, a0, 40.0),
                          layer(K::boundary_layer, 0.0, 1000.0, 100.0, a0, 20.0)});
    const double lo = std::erfc(1.0 / std::sqrt(2.0)) / 2.0;  // Phi(-1) = 0.1587
    const auto alpha = [&](double h) { return atm.aerosol_extinction_per_m(h); };
    // Elevated layer: 16 % at base - edge/2, 50 % at base, 84 % at base + edge/2, a0 inside.
    // (The other edges lie 9 or more s away: Phi(-9) ~ 1e-19.)
    EXPECT_NEAR(alpha(1900.0) / a0, lo, 1e-12);
    EXPECT_NEAR(alpha(2000.0) / a0, 0.5, 1e-12);
    EXPECT_NEAR(alpha(2100.0) / a0, 1.0 - lo, 1e-12);
    EXPECT_NEAR(alpha(3000.0) / a0, 1.0, 1e-12);
    EXPECT_NEAR(alpha(3900.0) / a0, 1.0 - lo, 1e-12);
    EXPECT_NEAR(alpha(4100.0) / a0, lo, 1e-12);
    // Boundary layer: full at the ground (no lower edge), 84 %/16 % at top -+ edge/2.
    EXPECT_NEAR(alpha(0.0) / a0, 1.0, 1e-12);
    EXPECT_NEAR(alpha(950.0) / a0, 1.0 - lo, 1e-12);
    EXPECT_NEAR(alpha(1050.0) / a0, lo, 1e-12);
    // Backscatter is alpha/S layer by layer.
    EXPECT_NEAR(atm.aerosol_backscatter_per_m_sr(3000.0), a0 / 40.0, 1e-18);
    EXPECT_NEAR(atm.aerosol_backscatter_per_m_sr(500.0), a0 / 20.0, 1e-18);
    EXPECT_NEAR(atm.aerosol_backscatter_per_m_sr(2000.0), 0.5 * a0 / 40.0, 1e-18);
    EXPECT_DOUBLE_EQ(atm.extinction_per_m(3000.0),
                     atm.molecular_extinction_per_m(3000.0) + atm.aerosol_extinction_per_m(3000.0));
    EXPECT_DOUBLE_EQ(
        atm.backscatter_per_m_sr(3000.0),
        atm.molecular_backscatter_per_m_sr(3000.0) + atm.aerosol_backscatter_per_m_sr(3000.0));
    // A sharp cloud: a0 inside, half at the edges, 0 outside.
    const Atmosphere cloud(532e-9, 0.0, {layer(K::cloud, 5000.0, 5300.0, 0.0, 1e-2)});
    EXPECT_EQ(cloud.aerosol_extinction_per_m(4999.9), 0.0);
    EXPECT_EQ(cloud.aerosol_extinction_per_m(5000.0), 0.5e-2);
    EXPECT_EQ(cloud.aerosol_extinction_per_m(5150.0), 1e-2);
    EXPECT_EQ(cloud.aerosol_extinction_per_m(5300.1), 0.0);
}

TEST(Atmosphere, AerosolOpticalDepthMatchesQuadrature) {
    using K = AerosolLayer::Kind;
    const Atmosphere atm(
        532e-9, 200.0,
        {layer(K::boundary_layer, 0.0, 1500.0, 200.0, 1e-4),
         layer(K::elevated, 3000.0, 3400.0, 400.0, 3e-5),
         layer(K::cloud, 6000.0, 6250.0, 0.0, 5e-3), layer(K::cloud, 9000.0, 9600.0, 60.0, 2e-3)});
    const auto aerosol = [&](double h) { return atm.aerosol_extinction_per_m(h); };
    const auto total = [&](double h) { return atm.extinction_per_m(h); };
    std::vector<double> breaks = us76_breaks(200.0);
    for (double b : {1500.0, 3000.0, 3200.0, 3400.0, 6000.0, 6250.0, 9000.0, 9600.0})
        breaks.push_back(b);
    for (double h :
         {5.0, 1000.0, 1500.0, 1700.0, 3200.0, 6100.0, 6250.0, 9300.0, 12000.0, 40000.0}) {
        const Atmosphere clear(532e-9, 200.0, {});
        const double tau_aerosol = atm.optical_depth(h) - clear.optical_depth(h);
        EXPECT_NEAR(tau_aerosol / quadrature(aerosol, h, breaks), 1.0, 1e-10) << "h = " << h;
        EXPECT_NEAR(atm.optical_depth(h) / quadrature(total, h, breaks), 1.0, 1e-10) << "h = " << h;
    }
}

TEST(Atmosphere, ReferenceIsAsDocumented) {
    const Atmosphere ref = Atmosphere::reference();
    EXPECT_EQ(ref.wavelength_m(), 532e-9);
    EXPECT_EQ(ref.station_altitude_m(), 100.0);
    ASSERT_EQ(ref.layers().size(), 1U);
    const AerosolLayer& bl = ref.layers()[0];
    EXPECT_EQ(bl.kind, AerosolLayer::Kind::boundary_layer);
    EXPECT_EQ(bl.top_m, 1500.0);
    EXPECT_EQ(bl.extinction_per_m, 1e-4);
    EXPECT_EQ(bl.lidar_ratio_sr, 50.0);
    // Aerosol optical depth 0.15: alpha_0 (top + s Psi(-top/s)), Psi(-15) ~ 1e-52.
    const Atmosphere clear(532e-9, 100.0, {});
    EXPECT_NEAR(ref.optical_depth(15000.0) - clear.optical_depth(15000.0), 0.15, 1e-15);
    // Inside the layer the aerosol dominates the backscatter: 2e-6 vs 1.6e-6 /(m sr).
    EXPECT_NEAR(ref.aerosol_backscatter_per_m_sr(500.0), 2e-6, 1e-15);
}

TEST(Atmosphere, TwoWayTransmissionIsExpMinusTwiceTheOpticalDepth) {
    const Atmosphere ref = Atmosphere::reference();
    EXPECT_EQ(ref.two_way_transmission(0.0), 1.0);
    double previous = 1.0;
    for (double h : {10.0, 500.0, 1500.0, 3000.0, 15000.0, 80000.0}) {
        const double t2 = ref.two_way_transmission(h);
        EXPECT_DOUBLE_EQ(t2, std::exp(-2.0 * ref.optical_depth(h))) << h;
        EXPECT_LT(t2, previous) << h;
        previous = t2;
    }
    // Above the boundary layer, at 15 km: exp(-2 (0.15 + tau_m)), tau_m ~ 0.1 from 100 m.
    EXPECT_NEAR(ref.two_way_transmission(15000.0), 0.60, 0.02);
}

TEST(Atmosphere, EvaluationClampsOutsideTheModelledRange) {
    const Atmosphere ref = Atmosphere::reference();
    EXPECT_EQ(ref.extinction_per_m(-10.0), ref.extinction_per_m(0.0));
    EXPECT_EQ(ref.backscatter_per_m_sr(kNaN), ref.backscatter_per_m_sr(0.0));
    EXPECT_EQ(ref.optical_depth(-1.0), 0.0);
    EXPECT_EQ(ref.optical_depth(kNaN), 0.0);
    EXPECT_EQ(ref.optical_depth(1e6), ref.optical_depth(kMaxHeight_m));
    EXPECT_EQ(ref.molecular_extinction_per_m(1e9), ref.molecular_extinction_per_m(kMaxHeight_m));
    EXPECT_TRUE(std::isfinite(ref.two_way_transmission(kMaxHeight_m)));
}

// ---------------------------------------------------------------------------------------
// Validation

TEST(Atmosphere, ValidationNamesTheParameter) {
    using K = AerosolLayer::Kind;
    const AerosolLayer ok = layer(K::elevated, 2000.0, 3000.0, 100.0, 1e-4);
    const auto with = [&](auto change) {
        AerosolLayer l = ok;
        change(l);
        return std::vector<AerosolLayer>{layer(K::boundary_layer, 0.0, 1500.0, 200.0, 1e-4), l};
    };
    expect_rejects("wavelength", [] { Atmosphere(0.1e-6, 0.0, {}); });
    expect_rejects("wavelength", [] { Atmosphere(kNaN, 0.0, {}); });
    expect_rejects("station_altitude", [] { Atmosphere(532e-9, -600.0, {}); });
    expect_rejects("station_altitude", [] { Atmosphere(532e-9, 6001.0, {}); });
    expect_rejects("layers[1].top_m",
                   [&] { Atmosphere(532e-9, 0.0, with([](auto& l) { l.top_m = 50001.0; })); });
    expect_rejects("layers[1].top_m",
                   [&] { Atmosphere(532e-9, 0.0, with([](auto& l) { l.top_m = kNaN; })); });
    expect_rejects("layers[1].base_m",
                   [&] { Atmosphere(532e-9, 0.0, with([](auto& l) { l.base_m = 3000.0; })); });
    expect_rejects("layers[1].base_m",
                   [&] { Atmosphere(532e-9, 0.0, with([](auto& l) { l.base_m = -1.0; })); });
    expect_rejects("layers[1].edge_m",
                   [&] { Atmosphere(532e-9, 0.0, with([](auto& l) { l.edge_m = 1000.1; })); });
    expect_rejects("layers[1].edge_m",
                   [&] { Atmosphere(532e-9, 0.0, with([](auto& l) { l.edge_m = -1.0; })); });
    expect_rejects("layers[1].extinction_per_m", [&] {
        Atmosphere(532e-9, 0.0, with([](auto& l) { l.extinction_per_m = 0.2; }));
    });
    expect_rejects("layers[1].extinction_per_m", [&] {
        Atmosphere(532e-9, 0.0, with([](auto& l) { l.extinction_per_m = -1e-6; }));
    });
    expect_rejects("layers[1].lidar_ratio_sr",
                   [&] { Atmosphere(532e-9, 0.0, with([](auto& l) { l.lidar_ratio_sr = 0.5; })); });
    expect_rejects("layers[1].lidar_ratio_sr", [&] {
        Atmosphere(532e-9, 0.0, with([](auto& l) { l.lidar_ratio_sr = 201.0; }));
    });
    // A boundary layer starts at the ground.
    expect_rejects("layers[0].base_m", [] {
        Atmosphere(532e-9, 0.0, {layer(K::boundary_layer, 100.0, 1500.0, 200.0, 1e-4)});
    });
    // Limits themselves are accepted.
    EXPECT_NO_THROW(Atmosphere(532e-9, 0.0, {layer(K::cloud, 0.0, 50000.0, 50000.0, 0.1, 200.0)}));
    EXPECT_NO_THROW(Atmosphere(0.2e-6, -500.0, {layer(K::elevated, 10.0, 20.0, 0.0, 0.0, 1.0)}));
}

}  // namespace
}  // namespace lidar::model
