// The atmosphere along a vertical lidar beam: molecular scattering from the U.S. Standard
// Atmosphere 1976 at the laser wavelength, plus aerosol layers with their lidar ratios.
//
// Conventions: heights h in metres above the lidar station (h = range: the beam points
// to the zenith); the station sits at `station_altitude_m` above sea level. Extinction
// alpha in 1/m, backscatter beta in 1/(m sr), lidar ratio S = alpha/beta in sr.
// Molecular: alpha_m = sigma_R(lambda) N(h), beta_m = alpha_m * 3/(8 pi) (Rayleigh phase
// function at 180 degrees, depolarisation neglected: < 1.5 % in beta), with the
// cross-section of Nicolet (1984) and the number density N = p/(k_B T) of US76.
// Aerosol layers are smooth slabs: alpha(h) = alpha_0 [Phi((h - base)/s) - Phi((h - top)/s)]
// with Phi the normal CDF and s = edge/2 (the extinction rises from 16 % to 84 % of alpha_0
// over `edge_m`); a boundary layer has base 0 and no lower edge. Optical depths are
// closed forms for the layers and a per-layer closed form for US76's isothermal and
// constant-lapse-rate layers, so transmission costs no quadrature.
//
// Threads: reentrant, immutable values. Errors: constructors throw ParameterError naming
// the parameter and its range; evaluation is noexcept for 0 <= h <= kMaxHeight_m and
// clamps outside it.
#pragma once

#include <cstdint>
#include <vector>

namespace lidar::model {

/// Heights above the station beyond which the atmosphere is not modelled.
inline constexpr double kMaxHeight_m = 80'000.0;

/// U.S. Standard Atmosphere 1976 below 86 km geometric altitude above sea level.
struct StandardAtmosphereState {
    double temperature_K;
    double pressure_Pa;
    double number_density_per_m3;
};
/// Throws ParameterError unless -5000 <= altitude <= 86000 m.
[[nodiscard]] StandardAtmosphereState us_standard_atmosphere_1976(double altitude_m);

/// Rayleigh scattering cross-section of air per molecule (Nicolet 1984), m^2.
/// Throws ParameterError unless 0.2e-6 <= wavelength <= 2.2e-6 m.
[[nodiscard]] double rayleigh_cross_section_m2(double wavelength_m);

struct AerosolLayer {
    enum class Kind : std::uint8_t { boundary_layer, elevated, cloud };
    Kind kind = Kind::boundary_layer;
    double base_m = 0.0;             ///< lower edge above the station; 0 for a boundary layer
    double top_m = 1500.0;           ///< upper edge above the station
    double edge_m = 200.0;           ///< 16 %-84 % width of each edge; 0: sharp
    double extinction_per_m = 1e-4;  ///< alpha_0 inside the layer
    double lidar_ratio_sr = 50.0;    ///< S = alpha/beta
};

class Atmosphere {
public:
    /// Throws ParameterError unless 0.2e-6 <= wavelength <= 2.2e-6 m, -500 <= station
    /// altitude <= 6000 m and, for every layer: 0 <= base < top <= 50 km, a boundary layer
    /// has base 0, 0 <= edge <= top - base, 0 <= extinction <= 0.1 /m and
    /// 1 <= lidar ratio <= 200 sr. Layer parameters are named "layers[i].<field>".
    Atmosphere(double wavelength_m, double station_altitude_m, std::vector<AerosolLayer> layers);

    /// The documented reference: 532 nm, station at 100 m, a 1.5-km boundary layer of
    /// alpha 1e-4 /m (aerosol optical depth 0.15) with S = 50 sr.
    [[nodiscard]] static Atmosphere reference();

    [[nodiscard]] double wavelength_m() const noexcept { return wavelength_m_; }
    [[nodiscard]] double station_altitude_m() const noexcept { return station_m_; }
    [[nodiscard]] const std::vector<AerosolLayer>& layers() const noexcept { return layers_; }

    [[nodiscard]] double molecular_extinction_per_m(double h_m) const noexcept;
    [[nodiscard]] double molecular_backscatter_per_m_sr(double h_m) const noexcept;
    [[nodiscard]] double aerosol_extinction_per_m(double h_m) const noexcept;
    [[nodiscard]] double aerosol_backscatter_per_m_sr(double h_m) const noexcept;
    [[nodiscard]] double extinction_per_m(double h_m) const noexcept;
    [[nodiscard]] double backscatter_per_m_sr(double h_m) const noexcept;
    /// One-way optical depth from the station to h: integral_0^h alpha.
    [[nodiscard]] double optical_depth(double h_m) const noexcept;
    /// Two-way transmission T(h)^2 = exp(-2 optical_depth(h)).
    [[nodiscard]] double two_way_transmission(double h_m) const noexcept;

private:
    double wavelength_m_;
    double station_m_;
    double sigma_m2_;  // Rayleigh cross-section at the wavelength
    std::vector<AerosolLayer> layers_;
};

}  // namespace lidar::model
