// Range-binned lidar return: the elastic lidar equation with the exact capture efficiency,
// a sky background, and photon-counting or analog detection. The simulated digitizer uses
// these functions; the focus estimator reads the Profile values they produce.
//
// Lidar equation, per shot, photoelectrons from range z:
//   dN/dz = N_0 * efficiency * A * eta(z) * beta(z) * T(z)^2 / z^2,
// N_0 = E lambda/(h c) photons per pulse, A = pi (D^2 - D_o^2)/4 the collecting area,
// beta and T from the Atmosphere (vertical beam, z = height above the station).
// Range gates: bin i spans ranges [r_0 + i dz, r_0 + (i + 1) dz], dz = c dt/2. A
// rectangular pulse of duration tau smears each gate over the pulse length L = c tau/2:
// the bin collects integral dN/dz * K_i(z) dz, with K_i the trapezoid (gate box convolved
// with the pulse box, unit height on the plateau when L <= dz, integral dz). The integral
// is adaptive: a 2-node rule exact for cubics where the return is smooth across the bin,
// refinement only where it changes within the bin (near field, layer edges); bins at
// ranges z <= f, where no real image exists, receive no signal.
// Sky background: photoelectrons per second = L_sky * filter_bandwidth * A * Omega *
// efficiency * lambda/(h c), Omega = pi (d_f/(2 f))^2 the fiber's field of view: a larger
// fiber pays for its capture with more background. It does not depend on the focus (an
// extended uniform source). Dark counts add to it.
//
// Detection, for N accumulated shots (one random draw per bin, however many shots):
// - photon counting: true counts n per shot-bin, non-paralysable dead time tau_d: the
//   recorded mean is n/(1 + n tau_d/t_bin) per shot; the N-shot sum is drawn from a
//   Poisson law of that mean (the sum of Poisson draws is Poisson; dead time makes the
//   true law slightly narrower, which the draw neglects).
// - analog: per shot, volts = offset + kappa * photoelectrons + electronic noise, sampled by
//   an ADC of `adc_bits` over [0, input_range] that clips at full scale; the recorded value
//   is the mean over shots in mV. The N-shot mean is Gaussian with variance
//   (sigma_e^2 + LSB^2/12 + kappa^2 F n_pe)/N, then rounded to the accumulated ADC code.
//
// Threads: reentrant. Errors: constructors throw ParameterError; expected_profile and
// simulate_profile do not throw for a validated scene.
#pragma once

#include <cstddef>
#include <cstdint>
#include <variant>
#include <vector>

#include "lidar/model/atmosphere.hpp"
#include "lidar/model/parameters.hpp"

namespace lidar::model {

inline constexpr double kSpeedOfLight_m_per_s = 299'792'458.0;
inline constexpr double kPlanck_J_s = 6.626'070'15e-34;

class Laser {
public:
    /// Throws ParameterError unless 0.2e-6 <= wavelength <= 2.2e-6 m,
    /// 0 < pulse energy <= 10 J, 0 <= pulse duration <= 1e-6 s, 0 < rate <= 1e6 Hz.
    Laser(double wavelength_m, double pulse_energy_J, double pulse_duration_s, double repetition_rate_hz);

    [[nodiscard]] double wavelength_m() const noexcept { return wavelength_m_; }
    [[nodiscard]] double pulse_energy_J() const noexcept { return energy_J_; }
    [[nodiscard]] double pulse_duration_s() const noexcept { return duration_s_; }
    [[nodiscard]] double repetition_rate_hz() const noexcept { return rate_hz_; }
    /// L = c tau/2, the range over which one pulse smears a gate.
    [[nodiscard]] double pulse_length_m() const noexcept;
    /// N_0 = E lambda/(h c).
    [[nodiscard]] double photons_per_pulse() const noexcept;

private:
    double wavelength_m_;
    double energy_J_;
    double duration_s_;
    double rate_hz_;
};

/// The digitizer's range gates.
class Sampling {
public:
    /// Throws ParameterError unless 1e-10 <= sample interval <= 1e-5 s, 16 <= bins <= 65536,
    /// 0 <= first-bin range <= 10 km and the last bin ends below kMaxHeight_m.
    Sampling(double sample_interval_s, std::size_t bins, double first_bin_range_m = 0.0);

    [[nodiscard]] double sample_interval_s() const noexcept { return dt_s_; }
    [[nodiscard]] std::size_t bins() const noexcept { return bins_; }
    [[nodiscard]] double first_bin_range_m() const noexcept { return r0_m_; }
    /// dz = c dt/2.
    [[nodiscard]] double bin_width_m() const noexcept;
    /// Range of the start of bin i, r_0 + i dz.
    [[nodiscard]] double bin_start_m(std::size_t i) const noexcept;
    /// Range of the centre of bin i.
    [[nodiscard]] double bin_centre_m(std::size_t i) const noexcept;

private:
    double dt_s_;
    std::size_t bins_;
    double r0_m_;
};

struct PhotonCountingDetector {
    double efficiency = 5e-4;     ///< photoelectrons per photon at the mirror (QE, optics, filter, ND)
    double dead_time_s = 4e-9;    ///< non-paralysable
    double dark_rate_hz = 100.0;

    /// Throws ParameterError named "detector.<field>" unless efficiency is in (0, 1],
    /// dead_time_s in [0, 1e-6] s and dark_rate_hz in [0, 1e7] Hz. SignalScene calls it.
    void validate() const;
};

struct AnalogDetector {
    double efficiency = 0.1;           ///< photoelectrons per photon at the mirror
    double mV_per_photoelectron = 5e-4;  ///< kappa: bin-mean voltage per photoelectron in the bin
    double excess_noise_factor = 1.2;  ///< F >= 1 (PMT gain statistics)
    double noise_rms_mV = 0.3;         ///< electronic noise per sample
    double offset_mV = 2.0;            ///< baseline
    unsigned adc_bits = 12;
    double input_range_mV = 500.0;     ///< full scale; samples clip there

    /// Throws ParameterError named "detector.<field>" unless efficiency is in (0, 1],
    /// mV_per_photoelectron in (0, 1e3] mV, excess_noise_factor in [1, 10], noise_rms_mV in
    /// [0, 1e3] mV, offset_mV in [-1e3, 1e3] mV, adc_bits in [8, 24] and input_range_mV in
    /// (0, 1e4] mV. SignalScene calls it.
    void validate() const;
};

using Detector = std::variant<PhotonCountingDetector, AnalogDetector>;

enum class DetectorKind : std::uint8_t { photon_counting, analog };

struct SkyBackground {
    double radiance_W_per_m2_sr_nm = 1e-4;  ///< night with some moonlight; clear day ~0.05
    double filter_bandwidth_nm = 0.5;

    /// Throws ParameterError unless "sky.radiance" is in [0, 10] W/(m^2 sr nm) and
    /// "sky.filter_bandwidth" in (0, 100] nm. SignalScene calls it.
    void validate() const;
};

/// Everything that decides a range-binned return: one value type, shared with the
/// simulated digitizer.
class SignalScene {
public:
    /// Throws ParameterError for a detector field out of range (named "detector.<field>":
    /// efficiency in (0, 1]; dead time in [0, 1e-6] s; dark rate in [0, 1e7] Hz; kappa in
    /// (0, 1e3] mV; F in [1, 10]; noise in [0, 1e3] mV; offset in [-1e3, 1e3] mV; bits in
    /// [8, 24]; range in (0, 1e4] mV), sky fields ("sky.radiance" in [0, 10],
    /// "sky.filter_bandwidth" in (0, 100] nm), shots in [1, 1e9], or a laser wavelength
    /// that differs from the atmosphere's by more than 1 nm ("laser.wavelength").
    SignalScene(Scene optics, Atmosphere atmosphere, Laser laser, Sampling sampling,
                Detector detector, SkyBackground sky, std::uint64_t shots);

    /// The documented reference scene (docs/CALIBRATION.md): the paper's Fig. 6 receiver
    /// at q = 0, a 532-nm, 2-uJ, 10-ns, 4-kHz laser, 40-MHz photon counting over 4096 bins
    /// (3.75 m, to 15.36 km), Atmosphere::reference(), night sky, 40 000 shots (10 s).
    [[nodiscard]] static SignalScene reference();

    [[nodiscard]] const Scene& optics() const noexcept { return optics_; }
    [[nodiscard]] const Atmosphere& atmosphere() const noexcept { return atmosphere_; }
    [[nodiscard]] const Laser& laser() const noexcept { return laser_; }
    [[nodiscard]] const Sampling& sampling() const noexcept { return sampling_; }
    [[nodiscard]] const Detector& detector() const noexcept { return detector_; }
    [[nodiscard]] DetectorKind detector_kind() const noexcept;
    [[nodiscard]] const SkyBackground& sky() const noexcept { return sky_; }
    [[nodiscard]] std::uint64_t shots() const noexcept { return shots_; }

    [[nodiscard]] SignalScene with_q(double q_m) const;
    [[nodiscard]] SignalScene with_alignment(const AlignmentValues& alignment) const;
    [[nodiscard]] SignalScene with_shots(std::uint64_t shots) const;
    [[nodiscard]] SignalScene with_laser(Laser laser) const;
    [[nodiscard]] SignalScene with_atmosphere(Atmosphere atmosphere) const;
    [[nodiscard]] SignalScene with_detector(Detector detector) const;
    [[nodiscard]] SignalScene with_sky(SkyBackground sky) const;

    /// Collecting area A = pi (D^2 - D_o^2)/4, m^2.
    [[nodiscard]] double collecting_area_m2() const noexcept;
    /// Omega = pi (d_f/(2 f))^2, sr.
    [[nodiscard]] double field_of_view_sr() const noexcept;
    /// Background photoelectrons per second (sky plus dark counts for photon counting).
    [[nodiscard]] double background_rate_hz() const noexcept;

private:
    Scene optics_;
    Atmosphere atmosphere_;
    Laser laser_;
    Sampling sampling_;
    Detector detector_;
    SkyBackground sky_;
    std::uint64_t shots_;
};

/// What a digitizer delivers for one accumulation, and where the stage stood.
struct Profile {
    DetectorKind kind = DetectorKind::photon_counting;
    std::uint64_t shots = 0;
    double bin_width_m = 0.0;
    double first_bin_range_m = 0.0;
    double stage_position_um = 0.0;
    /// Photon counting: counts summed over the shots. Analog: mean per shot, mV.
    std::vector<double> values;
};

/// The noise-free expectation of a profile, with its parts.
struct ExpectedProfile {
    DetectorKind kind = DetectorKind::photon_counting;
    std::uint64_t shots = 0;
    /// Signal photoelectrons per shot in each bin (before dead time and gain).
    std::vector<double> signal_pe;
    /// Background photoelectrons per shot in each bin (sky, and dark counts for photon counting).
    std::vector<double> background_pe;
    /// Expected recorded value per bin (the units of Profile::values): photon counting,
    /// the N-shot count sum after dead time; analog, the mean mV per shot, clipped.
    std::vector<double> mean;
    /// Variance of the recorded value per bin (before ADC rounding of analog data).
    std::vector<double> variance;
    /// Bins whose gate integral needed more than the base 2-node rule.
    std::size_t bins_refined = 0;
    /// Analog only: bins whose per-shot mean reached the ADC's full scale.
    std::size_t bins_clipped = 0;
};

/// The expected profile of a scene (the fiber at the scene's q). Relative accuracy of the
/// gate integrals: 1e-9.
[[nodiscard]] ExpectedProfile expected_profile(const SignalScene& scene);

/// One accumulated profile drawn around `expected`: one Poisson (photon counting) or
/// Gaussian (analog) draw per bin from the project's own generators, so a seed gives the
/// same profile on every platform. `stage_position_um` is recorded in the result.
[[nodiscard]] Profile simulate_profile(const SignalScene& scene, const ExpectedProfile& expected,
                                       std::uint64_t seed, double stage_position_um = 0.0);

}  // namespace lidar::model
