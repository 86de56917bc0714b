// The lane body of smallestEigenvectors (sym_eigen3.cpp), compiled there once per instruction set:
// `D` is a GCC vector of kLanes doubles and `sqrtInPlace` its square root, defined by the including
// namespace. Every step is the scalar path's (sym_eigen3.h) in the same order, in doubles: see
// sym_eigen3.cpp for why each is exact or rounds as the scalar one does. Not a header: no include
// guard, and nothing here may include anything.

// Solves kLanes matrices given as six rows of kLanes entries (xx, yy, zz, xy, xz, yz); writes the
// eigenvalues mu (three rows) and the smallest one's unit eigenvector (three rows). Returns the mask
// of the lanes that hold the scalar path's answer.
inline unsigned solveLanes(const double* in, double* mu_out, double* v_out) {
  D xx, yy, zz, xy, xz, yz;
  __builtin_memcpy(&xx, in + 0 * kLanes, sizeof(D));
  __builtin_memcpy(&yy, in + 1 * kLanes, sizeof(D));
  __builtin_memcpy(&zz, in + 2 * kLanes, sizeof(D));
  __builtin_memcpy(&xy, in + 3 * kLanes, sizeof(D));
  __builtin_memcpy(&xz, in + 4 * kLanes, sizeof(D));
  __builtin_memcpy(&yz, in + 5 * kLanes, sizeof(D));
  const D zero = D{}, one = zero + 1.0;
  const D t = xx + yy + zz;
  const D b00 = 3.0 * xx - t, b11 = 3.0 * yy - t, b22 = 3.0 * zz - t;
  const D b01 = 3.0 * xy, b02 = 3.0 * xz, b12 = 3.0 * yz;
  const D p = (b00 * b00 + b11 * b11 + b22 * b22) * 0.5 + b01 * b01 + b02 * b02 + b12 * b12;
  const D r = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02);
  const auto exact = (p > zero) & (p < kLaneLimitP);
  // 4 P^3 - 27 R^2, as 4 (P^3 - 8 R^2) + 5 R^2: every partial result is exact below the limit.
  const D r2 = r * r;
  const D disc = 4.0 * (p * p * p - 8.0 * r2) + 5.0 * r2;
  D sqrt_p = p;
  sqrtInPlace(sqrt_p);
  D c = ((3.0 * std::sqrt(3.0)) * r) / ((2.0 * p) * sqrt_p);
  c = c < -one ? -one : c;
  c = c > one ? one : c;
  const D scale = (2.0 * sqrt_p) / std::sqrt(3.0);
  const D ac = c < zero ? -c : c;
  // detail::trisectedCosine
  D y = (((-0.004035398716655251 * ac + 0.01751218857521032) * ac - 0.045921933130763676) * ac +
         0.16641172178759583) * ac + 0.866030432022691;
  const D f = (4.0 * y * y - 3.0) * y - ac;
  const D df = 12.0 * y * y - 3.0;
  const D ddf = 24.0 * y;
  y -= 2.0 * f * df / (2.0 * df * df - f * ddf);
  const auto negative = c < zero;
  const D steep = negative ? -(scale * y) : scale * y;
  const D slope = 3.0 * steep * steep - p;
  const D d = disc > zero ? disc / (slope * slope) : zero;
  D root = d;
  sqrtInPlace(root);
  const D half_root = 0.5 * root;
  const D lo = -0.5 * steep - half_root, hi = -0.5 * steep + half_root;
  const D mu0 = negative ? steep : lo, mu1 = negative ? lo : hi, mu2 = negative ? hi : steep;
  // detail::unitKernel of the rows of B - mu0 I, rank 2.
  const D r00 = b00 - mu0, r01 = b01, r02 = b02, r11 = b11 - mu0, r12 = b12, r22 = b22 - mu0;
  const D c01x = r01 * r12 - r02 * r11, c01y = r02 * r01 - r00 * r12, c01z = r00 * r11 - r01 * r01;
  const D c02x = r01 * r22 - r02 * r12, c02y = r02 * r02 - r00 * r22, c02z = r00 * r12 - r01 * r02;
  const D c12x = r11 * r22 - r12 * r12, c12y = r12 * r02 - r01 * r22, c12z = r01 * r12 - r11 * r02;
  const D n01 = c01x * c01x + c01y * c01y + c01z * c01z;
  const D n02 = c02x * c02x + c02y * c02y + c02z * c02z;
  const D n12 = c12x * c12x + c12y * c12y + c12z * c12z;
  const D s0 = r00 * r00 + r01 * r01 + r02 * r02;
  const D s1 = r01 * r01 + r11 * r11 + r12 * r12;
  const D s2 = r02 * r02 + r12 * r12 + r22 * r22;
  D s = s0 < s1 ? s1 : s0;
  s = s < s2 ? s2 : s;
  D best = n01, vx = c01x, vy = c01y, vz = c01z;
  auto take = n02 > best;
  best = take ? n02 : best, vx = take ? c02x : vx, vy = take ? c02y : vy, vz = take ? c02z : vz;
  take = n12 > best;
  best = take ? n12 : best, vx = take ? c12x : vx, vy = take ? c12y : vy, vz = take ? c12z : vz;
  const auto rank2 = best > 1e-24 * s * s;
  D norm = best;
  sqrtInPlace(norm);
  const D inv = one / norm;
  vx *= inv, vy *= inv, vz *= inv;
  __builtin_memcpy(mu_out + 0 * kLanes, &mu0, sizeof(D));
  __builtin_memcpy(mu_out + 1 * kLanes, &mu1, sizeof(D));
  __builtin_memcpy(mu_out + 2 * kLanes, &mu2, sizeof(D));
  __builtin_memcpy(v_out + 0 * kLanes, &vx, sizeof(D));
  __builtin_memcpy(v_out + 1 * kLanes, &vy, sizeof(D));
  __builtin_memcpy(v_out + 2 * kLanes, &vz, sizeof(D));
  const auto done = exact & rank2;
  unsigned mask = 0;
  for (int k = 0; k < kLanes; ++k) mask |= (done[k] != 0 ? 1U : 0U) << k;
  return mask;
}
