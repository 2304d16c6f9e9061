/* flexjoint: sin and cos that a compiler can vectorize across trajectories.
 *
 * Pasted into every generated <robot>.c by flexjoint.lanes. Branch-free, so that a
 * loop over lanes calling it vectorizes (libm's sin/cos are calls the vectorizer must
 * keep scalar). x = k pi/2 + r with |r| <= pi/4: k rounded by the 1.5 * 2^52 trick, r by a
 * three-part (Cody-Waite) pi/2 whose first two parts have 33 bits, exact for |k| < 2^20
 * (|x| < 1.6e6 rad). sin r, cos r by their Taylor series to r^17 and r^16 (truncation
 * below 1e-17 for |r| <= pi/4); the quadrant k mod 4 selects and signs them. Non-finite x
 * gives NaN. Needs IEEE double arithmetic in round-to-nearest: do not compile with
 * -ffast-math (it would fold the rounding trick away).
 */
#ifndef FJ_LANES_MATH_H
#define FJ_LANES_MATH_H

static inline void fj_sincos(double x, double *s, double *c) {
  const double round_magic = 6755399441055744.0;           /* 1.5 * 2^52 */
  const double two_over_pi = 0x1.45f306dc9c883p-1;
  const double pio2_1 = 0x1.921fb54400000p+0;              /* pi/2 = pio2_1 + pio2_2 + pio2_3 */
  const double pio2_2 = 0x1.0b4611a600000p-34;
  const double pio2_3 = 0x1.3198a2e037073p-69;
  double k = (x * two_over_pi + round_magic) - round_magic; /* nearest integer to x 2/pi */
  double r = ((x - k * pio2_1) - k * pio2_2) - k * pio2_3;
  double z = r * r;
  double sr = r + r * z * (-0.16666666666666666 + z * (0.008333333333333333
      + z * (-0.0001984126984126984 + z * (2.7557319223985893e-06
      + z * (-2.505210838544172e-08 + z * (1.6059043836821613e-10
      + z * (-7.647163731819816e-13 + z * 2.8114572543455206e-15)))))));
  double cr = 1.0 + z * (-0.5 + z * (0.041666666666666664 + z * (-0.001388888888888889
      + z * (2.48015873015873e-05 + z * (-2.755731922398589e-07
      + z * (2.08767569878681e-09 + z * (-1.1470745597729725e-11
      + z * 4.779477332387385e-14)))))));
  /* k mod 4 from f4 = k/4 - round(k/4): 0 -> 0, 1 -> 0.25, 2 -> +-0.5, 3 -> -0.25 */
  double q = k * 0.25;
  double f4 = q - ((q + round_magic) - round_magic);
  double a4 = f4 < 0 ? -f4 : f4;
  int odd = a4 == 0.25;
  int half = a4 == 0.5;
  double s0 = odd ? cr : sr;
  double c0 = odd ? sr : cr;
  *s = (half | (f4 == -0.25)) ? -s0 : s0;
  *c = (half | (f4 == 0.25)) ? -c0 : c0;
}

static inline double fj_sin(double x) { double s, c; fj_sincos(x, &s, &c); return s; }
static inline double fj_cos(double x) { double s, c; fj_sincos(x, &s, &c); return c; }

#endif
