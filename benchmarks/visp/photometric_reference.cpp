// ViSP reference for benchmarks/bench_servo.py: the photometric visual servoing scenario of ViSP's
// photometricVisualServoing example (Klimt texture, 6 DoF, luminance, LM then GN), timed per iteration.
// Build: g++ -O2 photometric_reference.cpp $(pkg-config --cflags --libs visp) -o photometric_reference
#include <chrono>
#include <cstdio>
#include <visp3/core/vpImage.h>
#include <visp3/core/vpImageTools.h>
#include <visp3/core/vpExponentialMap.h>
#include <visp3/io/vpImageIo.h>
#include <visp3/robot/vpImageSimulator.h>
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureLuminance.h>

int main(int argc, char **argv) {
  if (argc < 2) { std::fprintf(stderr, "usage: %s Klimt.pgm [max_iter]\n", argv[0]); return 2; }
  int max_iter = argc > 2 ? std::atoi(argv[2]) : 1500;
  vpImage<unsigned char> Itexture;
  vpImageIo::read(Itexture, argv[1]);
  vpColVector X[4];
  for (int i = 0; i < 4; i++) X[i].resize(3);
  X[0][0] = -0.3; X[0][1] = -0.215; X[0][2] = 0;
  X[1][0] = 0.3;  X[1][1] = -0.215; X[1][2] = 0;
  X[2][0] = 0.3;  X[2][1] = 0.215;  X[2][2] = 0;
  X[3][0] = -0.3; X[3][1] = 0.215;  X[3][2] = 0;
  vpImageSimulator sim;
  sim.setInterpolationType(vpImageSimulator::BILINEAR_INTERPOLATION);
  sim.init(Itexture, X);
  vpCameraParameters cam(870, 870, 160, 120);
  vpHomogeneousMatrix cdMo(0, 0, 1, 0, 0, 0);
  vpImage<unsigned char> Id(240, 320, 0), I(240, 320, 0);
  sim.setCameraPosition(cdMo);
  sim.getImage(Id, cam);
  vpHomogeneousMatrix cMo(0, 0, 1.2, vpMath::rad(15), vpMath::rad(-5), vpMath::rad(20));
  vpHomogeneousMatrix wMo, wMc = wMo * cMo.inverse();
  vpSimulatorCamera robot;
  robot.setSamplingTime(0.04);
  robot.setPosition(wMc);
  sim.setCameraPosition(cMo);
  sim.getImage(I, cam);
  vpFeatureLuminance sI, sId;
  sI.init(I.getHeight(), I.getWidth(), 1.0);
  sI.setCameraParameters(cam);
  sId.init(I.getHeight(), I.getWidth(), 1.0);
  sId.setCameraParameters(cam);
  sId.buildFrom(Id);
  vpMatrix Lsd;
  sId.interaction(Lsd);
  vpMatrix Hsd = Lsd.AtA();
  vpMatrix diagHsd(6, 6);
  diagHsd.eye(6);
  for (unsigned i = 0; i < 6; i++) diagHsd[i][i] = Hsd[i][i];
  double mu = 0.01, lambda = 30;
  vpColVector error, v;
  int iter = 0;
  double total_ms = 0;
  double terr = 1, rerr = 1;
  while (iter < max_iter) {
    auto t0 = std::chrono::steady_clock::now();
    cMo = robot.getPosition().inverse() * wMo;
    sim.setCameraPosition(cMo);
    sim.getImage(I, cam);
    sI.buildFrom(I);
    sI.error(sId, error);
    if (iter + 1 > 90) mu = 0.0001;  // the example switches to (almost) Gauss-Newton after 90 iterations
    double sse = error.sumSquare();
    if (getenv("TRACE") && iter % 50 == 0) std::fprintf(stderr, "it %d sse %.1f\n", iter, sse);
    vpMatrix H = ((mu * diagHsd) + Hsd).inverseByLU();
    v = -lambda * (H * Lsd.t() * error);
    robot.setVelocity(vpRobot::CAMERA_FRAME, v);
    auto t1 = std::chrono::steady_clock::now();
    total_ms += std::chrono::duration<double, std::milli>(t1 - t0).count();
    iter++;
    vpHomogeneousMatrix cdMc = cdMo * (robot.getPosition().inverse() * wMo).inverse();
    vpPoseVector p(cdMc);
    terr = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    rerr = std::sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5]);
    if (getenv("TRACE") && iter % 100 == 0) std::fprintf(stderr, "%d %.4f %.4f\n", iter, terr, rerr);
    if (terr < 0.0005 && rerr < 0.0005) break;
  }
  std::printf("{\"iterations\": %d, \"ms_per_iteration\": %.4f, \"position_error_m\": %.6g, "
              "\"rotation_error_rad\": %.6g, \"converged\": %s}\n",
              iter, total_ms / iter, terr, rerr, (terr < 0.0005 && rerr < 0.0005) ? "true" : "false");
  return 0;
}
