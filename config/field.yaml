# The field flagship scenario (issue 14 item 7): two robots 5 m apart in clear ocean water, the
# LOS turning at a constant 5°/s, 10 Hz, 1 Mbit/s OOK, lognormal fading and bubbles. ROS 2
# params-file format, read over config/paper.yaml (the paper keys are not used by this world).
# Angles are rad (REP-103); the comments give degrees. Sources: ANCHORS = shared/field/ANCHORS.md
# (the Tan group's TMECH system and the physics it cites); "assumption" marks our own choice.
/**:
  ros__parameters:
    world:
      model: field
    sample_period_s: 0.1            # 10 Hz (issue 14 item 7)
    steps: 600                      # 60 s per run
    seed: 0
    field:
      geometry_substeps: 5          # Q: gimbal and geometry every 20 ms (assumption; the 0.5°
                                    # of LOS motion per sample is resolved to 0.1°)
      messages:
        slots: 5                    # numbers per robot-to-robot message: the scanning agent's
                                    # [s_next (2), u (2), y] (assumption)
      water:
        type: clear_ocean           # c = 0.151 1/m, Petzold via Mobley (core/world/water.py)
        attenuation_per_m: 0.151    # used only when type is custom
      link:
        data_rate_bit_per_s: 1.0e+6 # 1 Mbit/s OOK (issue 14 item 7): 1e5 bits per sample
        fec_ber_limit: 3.8e-3       # HD-FEC limit, 7 % overhead (ANCHORS §3)
      ambient:
        background_power_w: 3.3333333e-8   # ambient light at the photodiode: I_b = ℛ P_b =
                                            # 10 nA, the paper's I_B (config/paper.yaml)
      fading:
        enabled: true
        scintillation_index: 0.1    # σ_I² (issue 14 item 7; weak turbulence, lognormal: ANCHORS §3)
        coherence_time_s: 0.01      # τc = 10 ms (issue 14 item 7)
        points_per_coherence_time: 8.0   # sub-step 1.25 ms: the oracle ceiling equals the
                                         # 16-point one within Monte Carlo noise (2 points:
                                         # -0.2 %; docs/field.md "Fading", convergence table)
        direction_correlation: 0.0  # independent directions (docs/field.md "Fading")
      bubbles:
        enabled: true
        rate_per_s: 0.0083333333    # one event per 120 s (issue 14 item 7)
        duration_s: 0.02            # 20 ms (issue 14 item 7)
        depth_db: 20.0              # deep fade (assumption; any depth > 5 dB breaks the link)
        shared: true                # one bubble cloud crosses both beams (docs/field.md)
      led:
        pattern: gaussian
        width_rad: 0.19198621772    # 11°, 1/e half-width of exp(-(ψ/w)²) (ANCHORS §1)
        lambertian_order: 1.0       # used only for pattern lambertian
        intensity_w_per_sr: 0.0181878082    # on-axis, LED on: the aligned, unfaded BER at 5 m
                                    # is 1e-6 (issue 14 item 7). Computed by
                                    # core/world/link_budget.led_intensity_for_ber: Q(1e-6) =
                                    # 4.753, σ₀ = 1.078 nA, I₁ = 2Qσ₀ + 2qBQ² = 10.25 nA,
                                    # P_rx = I₁/ℛ = 34.2 nW, I = P_rx d² e^(cd) / A_rx.
                                    # Total LED power ≈ 2.1 mW (optics.led_total_power_w).
      receiver:
        pattern: gaussian
        width_rad: 0.26179938780    # 15°, 1/e half-width (ANCHORS §1)
        lambertian_order: 1.0       # used only for pattern lambertian
        fov_rad: 0.52359877560      # 30°, used only for pattern cosine_fov
        area_m2: 1.0e-4             # 1 cm² collecting aperture (assumption)
      frontend:
        model: photodiode
        responsivity_a_per_w: 0.3   # Si PIN near 520 nm (assumption, typical datasheet value)
        transimpedance_ohm: 1.0e+5  # R_F 100 kΩ (assumption): 4kT/R_F = (0.40 pA)²/Hz
        post_gain: 500.0            # RSSI stage before the Vd ADC: aligned Vd ≈ 0.8 V
        bandwidth_hz: 1.0e+6        # B = R_b (assumption; NRZ receivers use 0.5-1 R_b)
        dark_current_a: 1.0e-9      # Si PIN at bias (assumption)
        amplifier_noise_a_per_sqrt_hz: 1.0e-12   # TIA input current noise (assumption)
        temperature_k: 288.15       # 15 °C water
        adc_bits: 16                # Vd ADC: 50 µV LSB over 3.3 V (assumption)
        adc_full_scale_v: 3.3
        vd_window_s: 0.1            # Vd = mean over the whole sample (an RSSI averaging it)
        vd_noise_std_v: 0.0         # direct_voltage only
        bit_noise_std_v: 0.0        # direct_voltage only
      gimbal:
        rate_limit_rad_per_s: [1.0471975512, 1.0471975512]   # 60°/s (issue 14 item 7)
        accel_limit_rad_per_s2: [5.2359877560, 5.2359877560] # 300°/s² (issue 14 item 7)
        joint_lower_rad: [-6.2831853072, -1.5707963268]      # pan ±360° (cable wrap), tilt ±90°
                                    # (at a limit the oracle unwinds a whole turn)
        joint_upper_rad: [6.2831853072, 1.5707963268]
        command_latency_s: 0.01     # 10 ms from command to motion (assumption: one servo cycle)
        encoder_noise_std_rad: 1.0e-4          # 0.006° (assumption)
        encoder_resolution_rad: 3.8349519697e-4 # 14-bit absolute encoder, 2π/16384
        initial_error_rad: 0.17453292520       # 10° on each robot (issue 15's acquisition case)
        initial_error_direction: random
      imu:
        gyro_noise_std_rad_per_s: 7.7e-4   # 0.014 °/s/√Hz MEMS gyro over a 0.1 s mean
                                           # (assumption: ND/√Δ)
        gyro_bias_std_rad_per_s: 1.7453e-3 # 0.1 °/s turn-on bias (assumption)
      # Hardware is shared by both robots; a robot's own value of any led, receiver,
      # frontend, gimbal or imu key goes under its name, e.g. robot_a: {led:
      # {intensity_w_per_sr: 0.009}} (docs/field.md "Field parameters").
      robot_a:
        motion:
          kind: static              # at the centre of robot B's circle
          position_m: [0.0, 0.0, 0.0]
          velocity_m_per_s: [0.0, 0.0, 0.0]
          circle_centre_m: [0.0, 0.0, 0.0]
          rate_rad_per_s: 0.0
          period_s: 4.0                     # los_sinusoid only (issue 16: 20, 8, 4 s)
          attitude_rpy_rad: [0.0, 0.0, 0.0]      # facing +x, towards robot B
          yaw_rate_rad_per_s: 0.0
          waypoints_csv: ''
          sway:
            amplitude_m: [0.0, 0.0, 0.0]
            period_s: [0.0, 0.0, 0.0]
            ou_std_m: [0.0, 0.0, 0.0]
            ou_time_constant_s: 1.0
            amplitude_rad: [0.0, 0.0, 0.0]
            ou_std_rad: [0.0, 0.0, 0.0]
      robot_b:
        motion:
          kind: los_turn            # circles robot A at d = 5 m: the LOS turns at 5°/s
          position_m: [5.0, 0.0, 0.0]            # d = 5 m (issue 14 item 7)
          velocity_m_per_s: [0.0, 0.0, 0.0]
          circle_centre_m: [0.0, 0.0, 0.0]
          rate_rad_per_s: 0.087266462600         # 5°/s (issue 14 item 7)
          period_s: 4.0
          attitude_rpy_rad: [0.0, 0.0, 3.1415926536]   # facing -x, towards robot A
          yaw_rate_rad_per_s: 0.0
          waypoints_csv: ''
          sway:
            amplitude_m: [0.0, 0.0, 0.0]
            period_s: [0.0, 0.0, 0.0]
            ou_std_m: [0.0, 0.0, 0.0]
            ou_time_constant_s: 1.0
            amplitude_rad: [0.0, 0.0, 0.0]
            ou_std_rad: [0.0, 0.0, 0.0]
      scoring:
        error_threshold_rad: 0.017453292520    # 1° (issue 14 item 9, acquisition)
        acquisition_window_s: 1.0              # first 1 s under the thresholds (item 9)
        divergence_rad: 0.34906585040          # 20° throughout the final part (item 9)
        final_fraction: 0.2                    # last 20 % of the run (the anchor's metric)
        lock_deadline_s: 5.0                   # not locked by 5 s (issue 15's p99 target):
                                               # unavailable from then on
      estimator:                    # the scanning agent's tuning (optional keys; docs/field.md)
        turns:                      # used where the agent takes turns (Vd averaged over the
                                    # whole sample, fading on: this file); measured against
                                    # simultaneous scans: docs/estimator.md, "Turn-taking"
          block_samples: 16         # 1.6 s per turn (1000-run measurement, commit 1f9fc59)
          return_samples: 4         # the last 4 of a turn return to the centre (assumption:
                                    # the servo settles, the other sees the LED still)
          scan:
            points: 16              # a slow 16-point circle (flown by this servo)
            slot_periods: [1, 1]    # both robots on the same circle, in their own turns
            radius_link_down_rad: 0.24434609527920614  # 14° while no message arrives
            radius_max_rad: 0.24434609527920614        # at most 14° with the link up (the
                                                       # information grows as r²; the circle
                                                       # is flown: 5.5° a sample, the rate
                                                       # limit 6°; docs/field.md)
            radius_std_factor: 16.0                    # radius = 16 angle std (fading: a scan
                                                       # of radius r learns ~ r² through it)
            lock_std_rad: 0.008726646259971648         # 0.5°: under it the scan floor (0.3°)
          search:
            step_rad: 0.10471975511965978              # 6° of spiral per sample
            spacing_rad: 0.17453292519943295           # 10° between the spiral's turns
          max_step_rad: 0.05235987755982989            # 3° centre step per sample in a turn
          log_gain_std: 1.0         # the log gain restarts at each own turn (the other moved)
          two_way:                  # the "heard you" rule (needs field.messages.slots: 6)
            radius_max_rad: 0.0     # off: measured worse (docs/estimator.md, "Two-way")
            uncertain_samples: 2    # after a two-way sample, a lost message: sample not used
        scan:
          radius_resolution_rad: 0.026179938779914945  # radius in 1.5° quanta (assumption)
        control:
          gain: 1.0                 # u = e_hat: the whole estimated error in one step
        observability_window_samples: 8                # the observability figure's window
        search:
          max_rad: 0.6981317007977318                  # 40°: the spiral's reach (assumption)
          block_samples: 20         # not taking turns: the spirals advance in alternate
                                    # blocks of 20 samples (here only with the fading off)
        link:
          lost_snr: 10.0            # a sample under 10 photodiode noise stds is weak
          acquire_snr: 20.0         # back to tracking over 20 stds (assumption)
          lost_samples: 3           # 3 weak samples in a row: the link is lost (0.3 s)
        rate_bank:                  # the scanning_* pairs' LOS-rate bootstrap (docs/field.md,
                                    # "The multiple-model rate bootstrap")
          enabled: true
          pan_rates_rad_s: [-0.10471975511965978, -0.05235987755982989, 0.0,
                            0.05235987755982989, 0.10471975511965978]   # -6, -3, 0, 3, 6 °/s
          window_samples: 80        # 8 s of score
          temperature: 1.0          # the likelihood weights as they are
          gate_nis: 100.0           # the agent's own gate
