package bench;

import boofcv.alg.geo.MultiViewOps;
import boofcv.alg.geo.trifocal.TrifocalExtractGeometries;
import boofcv.alg.geo.trifocal.TrifocalTransfer;
import boofcv.struct.geo.TrifocalTensor;
import georegression.geometry.GeometryMath_F64;
import georegression.struct.point.Point2D_F64;
import georegression.struct.point.Point3D_F64;
import georegression.struct.point.Vector3D_F64;
import java.lang.management.ManagementFactory;
import java.lang.management.ThreadMXBean;
import java.util.ArrayList;
import java.util.Arrays;
import java.util.List;
import java.util.Locale;
import java.util.SplittableRandom;
import org.ejml.data.DMatrixRMaj;

/**
 * Times BoofCV 1.2.2 on the operations our geometry core also offers, per item after JIT
 * warm-up, and prints one JSON object per line (the format of bench/native/trifocal_floor.c).
 *
 * <pre>
 *   java -jar boofcv-harness.jar bench [--rounds R] [--min-ms M] [--warmup-ms W] N [N ...]
 *   java -jar boofcv-harness.jar mapping      cameras and BoofCV's tensors as JSON, to compare
 *   java -jar boofcv-harness.jar estimate IN OUT [--rounds R] [--warmup-ms W]   (EstimationBench)
 * </pre>
 *
 * <p>Ops: construct = MultiViewOps.createTrifocal(P1, P2, P3); transfer_points =
 * TrifocalTransfer.transfer_1_to_3 for N point pairs with one tensor (setTrifocal once per pass,
 * as our route computes F once per request); extract_epipoles_fundamentals = epipoles e2, e3
 * and fundamentals F21, F31 of each of N tensors with one reused TrifocalExtractGeometries (the
 * engine behind MultiViewOps.extractEpipoles and MultiViewOps.trifocalToFundamental; calling
 * those two separately builds it twice and does its five SVDs twice, timed as
 * extract_epipoles_fundamentals_static).
 *
 * <p>Extra op, for a like-for-like transfer: TrifocalTransfer first moves both points onto
 * their epipolar lines (EpipolarMinimizeGeometricError, Hartley-Sturm), which the service's transfer
 * does not; transfer_points_perpendicular does only what the service does, with BoofCV's pieces: the
 * line through m2 perpendicular to the epipolar line F21 m1, then
 * MultiViewOps.transfer_1_to_3(T, m1, l2).
 *
 * <p>Index mapping, found by the numeric check of {@link #mappingCheck}: BoofCV builds
 * T_i(q, r) = (-1)^i det[P1 without row i; P2[q]; P3[r]] (Hartley and Zisserman, p. 415), and
 * (-1)^1 det[rows 0, 2] = det[rows 2, 0], so with PAIRS = [(1,2), (2,0), (0,1)]
 *
 * <pre>
 *   ours T[n][u][v] == tensor.getT(n).get(u, v)   (T1, T2, T3 = T[0], T[1], T[2]), scale +1
 * </pre>
 *
 * <p>and BoofCV's F21 (x2^T F21 x1 = 0) is the paper's F_12, its e2, e3 are e_21, e_31.
 */
public final class BoofcvBench {
    /** Same as the C program's default: java.util.SplittableRandom is splitmix64. */
    static final long SEED = 20240905L;

    /** Results are folded into this, so the JIT cannot drop the work. */
    static volatile double sink;

    interface Pass {
        /** One pass over the first n items; returns something that depends on every result. */
        double run(int n);
    }

    // ------------------------------------------------------------------ inputs

    /** N random camera triples, entries uniform in [-1, 1), in the C program's order. */
    static DMatrixRMaj[][] randomCameras(int n, long seed) {
        SplittableRandom rng = new SplittableRandom(seed);
        DMatrixRMaj[][] out = new DMatrixRMaj[n][3];
        for (int i = 0; i < n; i++) {
            for (int c = 0; c < 3; c++) {
                DMatrixRMaj P = new DMatrixRMaj(3, 4);
                for (int k = 0; k < 12; k++) P.data[k] = 2.0 * rng.nextDouble() - 1.0;
                out[i][c] = P;
            }
        }
        return out;
    }

    static double[][] rotation(double ax, double ay) {
        double cx = Math.cos(ax), sx = Math.sin(ax), cy = Math.cos(ay), sy = Math.sin(ay);
        double[][] Rx = {{1, 0, 0}, {0, cx, -sx}, {0, sx, cx}};
        double[][] Ry = {{cy, 0, sy}, {0, 1, 0}, {-sy, 0, cy}};
        double[][] R = new double[3][3];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                for (int k = 0; k < 3; k++) R[i][j] += Rx[i][k] * Ry[k][j];
        return R;
    }

    /** P = K [R | t] with a 640x480 pinhole K: a camera triple a point transfer makes sense for. */
    static DMatrixRMaj pinhole(double ax, double ay, double[] t) {
        double[][] K = {{500, 0, 320}, {0, 500, 240}, {0, 0, 1}};
        double[][] R = rotation(ax, ay);
        DMatrixRMaj P = new DMatrixRMaj(3, 4);
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) {
                double s = 0;
                for (int k = 0; k < 3; k++) s += K[i][k] * R[k][j];
                P.set(i, j, s);
            }
            double s = 0;
            for (int k = 0; k < 3; k++) s += K[i][k] * t[k];
            P.set(i, 3, s);
        }
        return P;
    }

    static DMatrixRMaj[] sceneCameras() {
        return new DMatrixRMaj[] {
            pinhole(0, 0, new double[] {0, 0, 0}),
            pinhole(0.02, -0.1, new double[] {-1, 0.1, 0}),
            pinhole(-0.05, 0.12, new double[] {1, -0.05, 0.2}),
        };
    }

    static double[] project(DMatrixRMaj P, double[] X) {
        double[] m = new double[3];
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 4; c++) m[r] += P.get(r, c) * X[c];
        return m;
    }

    // ------------------------------------------------------------------ eq. 22, for the check

    static double det4(double[][] M) {
        double s = 0;
        for (int c = 0; c < 4; c++) {
            double[][] m = new double[3][3];
            for (int r = 1; r < 4; r++)
                for (int cc = 0, k = 0; cc < 4; cc++)
                    if (cc != c) m[r - 1][k++] = M[r][cc];
            double d3 = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                    - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                    + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
            s += ((c & 1) == 1 ? -1 : 1) * M[0][c] * d3;
        }
        return s;
    }

    static final int[][] PAIRS = {{1, 2}, {2, 0}, {0, 1}};

    /** eq. 22 of docs/conventions.md: T[n][u][v] = det[Pi[PAIRS[n]]; Pj[u]; Pk[v]], flattened as 9n + 3u + v. */
    static double[] specTensor(DMatrixRMaj Pi, DMatrixRMaj Pj, DMatrixRMaj Pk) {
        double[] T = new double[27];
        for (int n = 0; n < 3; n++)
            for (int u = 0; u < 3; u++)
                for (int v = 0; v < 3; v++) {
                    double[][] M = new double[4][4];
                    for (int c = 0; c < 4; c++) {
                        M[0][c] = Pi.get(PAIRS[n][0], c);
                        M[1][c] = Pi.get(PAIRS[n][1], c);
                        M[2][c] = Pj.get(u, c);
                        M[3][c] = Pk.get(v, c);
                    }
                    T[9 * n + 3 * u + v] = det4(M);
                }
        return T;
    }

    static final int[][] PERMS = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};

    /**
     * Which reading of BoofCV's tensor, B[a][b][c] = getT(a).get(b, c), equals ours up to scale:
     * for each of the six orders of the axes, B[idx[p0]][idx[p1]][idx[p2]] against
     * T[idx[0]][idx[1]][idx[2]], the least-squares scale and the worst relative residual over
     * all the triples. The identity order with scale +1 is what BoofCV's source says; this
     * confirms it on numbers.
     */
    static String mappingCheck(DMatrixRMaj[][] cams) {
        StringBuilder sb = new StringBuilder();
        String best = null;
        double bestErr = Double.POSITIVE_INFINITY;
        for (int[] p : PERMS) {
            double worst = 0, scaleMin = Double.POSITIVE_INFINITY, scaleMax = Double.NEGATIVE_INFINITY;
            for (DMatrixRMaj[] c : cams) {
                double[] T = specTensor(c[0], c[1], c[2]);
                TrifocalTensor B = MultiViewOps.createTrifocal(c[0], c[1], c[2], null);
                double[] b = new double[27];
                for (int n = 0; n < 3; n++)
                    for (int u = 0; u < 3; u++)
                        for (int v = 0; v < 3; v++) {
                            int[] idx = {n, u, v};
                            b[9 * n + 3 * u + v] = B.getT(idx[p[0]]).get(idx[p[1]], idx[p[2]]);
                        }
                double tb = 0, tt = 0;
                for (int k = 0; k < 27; k++) {
                    tb += T[k] * b[k];
                    tt += T[k] * T[k];
                }
                double s = tb / tt, err = 0, nb = 0;
                for (int k = 0; k < 27; k++) {
                    err = Math.max(err, Math.abs(b[k] - s * T[k]));
                    nb = Math.max(nb, Math.abs(b[k]));
                }
                worst = Math.max(worst, err / nb);
                scaleMin = Math.min(scaleMin, s);
                scaleMax = Math.max(scaleMax, s);
            }
            String axes = "nuv";
            String reading = String.format("getT(%c).get(%c,%c)", axes.charAt(p[0]),
                    axes.charAt(p[1]), axes.charAt(p[2]));
            if (sb.length() > 0) sb.append(',');
            sb.append(String.format(Locale.ROOT,
                    "{\"reading\":\"%s\",\"max_rel_err\":%.3e,\"scale_min\":%.17g,\"scale_max\":%.17g}",
                    reading, worst, scaleMin, scaleMax));
            if (worst < bestErr) {
                bestErr = worst;
                best = reading;
            }
        }
        return String.format(Locale.ROOT,
                "{\"impl\":\"boofcv\",\"check\":\"tensor_mapping\",\"triples\":%d,"
                        + "\"best\":\"T[n][u][v] = %s\",\"best_max_rel_err\":%.3e,\"candidates\":[%s]}",
                cams.length, best, bestErr, sb);
    }

    /** Transfer and extraction on noise-free scene points, against the known answers. */
    static String accuracyCheck() {
        DMatrixRMaj[] P = sceneCameras();
        TrifocalTensor T = MultiViewOps.createTrifocal(P[0], P[1], P[2], null);
        TrifocalTransfer transfer = new TrifocalTransfer();
        transfer.setTrifocal(T);
        SplittableRandom rng = new SplittableRandom(SEED);
        Point3D_F64 out = new Point3D_F64();
        double worst = 0;
        for (int i = 0; i < 100; i++) {
            double[] X = {4 * rng.nextDouble() - 2, 3 * rng.nextDouble() - 1.5, 4 + 4 * rng.nextDouble(), 1};
            double[] m1 = project(P[0], X), m2 = project(P[1], X), m3 = project(P[2], X);
            transfer.transfer_1_to_3(m1[0] / m1[2], m1[1] / m1[2], m2[0] / m2[2], m2[1] / m2[2], out);
            double dx = out.x / out.z - m3[0] / m3[2], dy = out.y / out.z - m3[1] / m3[2];
            worst = Math.max(worst, Math.hypot(dx, dy));
        }
        // e2 must be the image in view 2 of the centre of view 1 (e_21), e3 that in view 3 (e_31)
        TrifocalExtractGeometries ex = new TrifocalExtractGeometries();
        ex.setTensor(T);
        Point3D_F64 e2 = new Point3D_F64(), e3 = new Point3D_F64();
        ex.extractEpipoles(e2, e3);
        double[] C1 = {0, 0, 0, 1}; // P1 = K [I | 0]
        double[] e21 = project(P[1], C1), e31 = project(P[2], C1);
        double sin2 = sinAngle(new double[] {e2.x, e2.y, e2.z}, e21);
        double sin3 = sinAngle(new double[] {e3.x, e3.y, e3.z}, e31);
        return String.format(Locale.ROOT,
                "{\"impl\":\"boofcv\",\"check\":\"transfer_and_epipoles\",\"transfer_max_px_err\":%.3e,"
                        + "\"e2_vs_e21_sin\":%.3e,\"e3_vs_e31_sin\":%.3e}",
                worst, sin2, sin3);
    }

    static double sinAngle(double[] a, double[] b) {
        double[] c = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
        return Math.sqrt(dot(c, c) / (dot(a, a) * dot(b, b)));
    }

    static double dot(double[] a, double[] b) {
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    }

    // ------------------------------------------------------------------ timing

    static final ThreadMXBean THREADS = ManagementFactory.getThreadMXBean();

    /** This thread's CPU seconds by the end of the last call of {@link #seconds}. */
    static double lastCpu;

    /**
     * Wall seconds per pass (the figure); this thread's CPU time goes to lastCpu, since on a
     * shared machine the two differ by the time other processes took the core (GC and JIT
     * threads are not in it).
     */
    static double seconds(Pass pass, int n, long passes) {
        long c0 = THREADS.getCurrentThreadCpuTime();
        long t0 = System.nanoTime();
        double acc = 0;
        for (long p = 0; p < passes; p++) acc += pass.run(n);
        long t1 = System.nanoTime();
        lastCpu = (THREADS.getCurrentThreadCpuTime() - c0) * 1e-9 / passes;
        sink += acc;
        return (t1 - t0) * 1e-9 / passes;
    }

    static double median(double[] x) {
        double[] s = x.clone();
        Arrays.sort(s);
        int k = s.length;
        return k % 2 == 1 ? s[k / 2] : 0.5 * (s[k / 2 - 1] + s[k / 2]);
    }

    /** Runs the pass on `nmax` items until warmMs have gone by, so C2 has compiled it. */
    static void warmUp(Pass pass, int nmax, double warmMs) {
        long end = System.nanoTime() + (long) (warmMs * 1e6);
        int rounds = 0;
        while (System.nanoTime() < end || rounds < 3) {
            sink += pass.run(nmax);
            rounds++;
        }
    }

    static void time(String op, Pass pass, int n, int rounds, double minMs) {
        // warm-up rounds at this N, which also choose how many passes make one sample >= minMs
        long passes = 1;
        for (;;) {
            double dt = seconds(pass, n, passes) * passes;
            if (dt * 1e3 >= minMs) break;
            passes *= dt > 0 ? Math.max(2, Math.min(100, (long) Math.ceil(1.2 * minMs / (dt * 1e3)))) : 100;
        }
        seconds(pass, n, passes);
        double[] t = new double[rounds], cpu = new double[rounds];
        for (int r = 0; r < rounds; r++) {
            t[r] = seconds(pass, n, passes);
            cpu[r] = lastCpu;
        }
        double median = median(t), best = Arrays.stream(t).min().getAsDouble(), cpuMedian = median(cpu);
        System.out.println(String.format(Locale.ROOT,
                "{\"impl\":\"boofcv\",\"op\":\"%s\",\"n\":%d,\"seconds\":%.6e,\"best_seconds\":%.6e,"
                        + "\"cpu_seconds\":%.6e,\"per_item_ns\":%.3f,\"best_per_item_ns\":%.3f,"
                        + "\"cpu_per_item_ns\":%.3f,\"reps\":%d,\"passes_per_rep\":%d}",
                op, n, median, best, cpuMedian, 1e9 * median / n, 1e9 * best / n, 1e9 * cpuMedian / n,
                rounds, passes));
        System.out.flush();
    }

    static void bench(int[] ns, int rounds, double minMs, double warmMs, List<String> only) {
        int nmax = Arrays.stream(ns).max().getAsInt();

        // construct: N random camera triples, as in the C program
        DMatrixRMaj[][] cams = randomCameras(nmax, SEED);
        TrifocalTensor[] tensors = new TrifocalTensor[nmax];
        for (int i = 0; i < nmax; i++) tensors[i] = new TrifocalTensor();
        Pass construct = n -> {
            double acc = 0;
            for (int i = 0; i < n; i++) {
                TrifocalTensor T = MultiViewOps.createTrifocal(cams[i][0], cams[i][1], cams[i][2], tensors[i]);
                acc += T.T1.data[0];
            }
            return acc;
        };

        // extraction from the tensors of those triples
        TrifocalExtractGeometries ex = new TrifocalExtractGeometries();
        Point3D_F64 e2 = new Point3D_F64(), e3 = new Point3D_F64();
        DMatrixRMaj F21 = new DMatrixRMaj(3, 3), F31 = new DMatrixRMaj(3, 3);
        for (int i = 0; i < nmax; i++) MultiViewOps.createTrifocal(cams[i][0], cams[i][1], cams[i][2], tensors[i]);
        Pass extract = n -> {
            double acc = 0;
            for (int i = 0; i < n; i++) {
                ex.setTensor(tensors[i]);
                ex.extractEpipoles(e2, e3);
                ex.extractFundmental(F21, F31);
                acc += e2.x + e3.x + F21.data[0] + F31.data[0];
            }
            return acc;
        };
        Pass extractStatic = n -> {
            double acc = 0;
            for (int i = 0; i < n; i++) {
                MultiViewOps.extractEpipoles(tensors[i], e2, e3);
                MultiViewOps.trifocalToFundamental(tensors[i], F21, F31);
                acc += e2.x + e3.x + F21.data[0] + F31.data[0];
            }
            return acc;
        };

        // transfer: one scene tensor, N noisy point pairs (0.5 px) of points in front of the cameras
        DMatrixRMaj[] P = sceneCameras();
        TrifocalTensor sceneT = MultiViewOps.createTrifocal(P[0], P[1], P[2], null);
        SplittableRandom rng = new SplittableRandom(SEED + 1);
        double[] x1 = new double[nmax], y1 = new double[nmax], x2 = new double[nmax], y2 = new double[nmax];
        for (int i = 0; i < nmax; i++) {
            double[] X = {4 * rng.nextDouble() - 2, 3 * rng.nextDouble() - 1.5, 4 + 4 * rng.nextDouble(), 1};
            double[] m1 = project(P[0], X), m2 = project(P[1], X);
            x1[i] = m1[0] / m1[2] + rng.nextDouble() - 0.5;
            y1[i] = m1[1] / m1[2] + rng.nextDouble() - 0.5;
            x2[i] = m2[0] / m2[2] + rng.nextDouble() - 0.5;
            y2[i] = m2[1] / m2[2] + rng.nextDouble() - 0.5;
        }
        TrifocalTransfer transfer = new TrifocalTransfer();
        Point3D_F64[] out = new Point3D_F64[nmax];
        for (int i = 0; i < nmax; i++) out[i] = new Point3D_F64();
        Pass transferPass = n -> {
            transfer.setTrifocal(sceneT);
            double acc = 0;
            for (int i = 0; i < n; i++) {
                transfer.transfer_1_to_3(x1[i], y1[i], x2[i], y2[i], out[i]);
                acc += out[i].z;
            }
            return acc;
        };
        TrifocalExtractGeometries exScene = new TrifocalExtractGeometries();
        DMatrixRMaj G21 = new DMatrixRMaj(3, 3), G31 = new DMatrixRMaj(3, 3);
        Point2D_F64 m1 = new Point2D_F64();
        Point3D_F64 la = new Point3D_F64();
        Vector3D_F64 l2 = new Vector3D_F64();
        Pass transferPerp = n -> {
            exScene.setTensor(sceneT);
            exScene.extractFundmental(G21, G31);
            double acc = 0;
            for (int i = 0; i < n; i++) {
                m1.setTo(x1[i], y1[i]);
                GeometryMath_F64.mult(G21, m1, la); // epipolar line of m1 in view 2
                l2.setTo(la.y, -la.x, -x2[i] * la.y + y2[i] * la.x); // through m2, perpendicular
                MultiViewOps.transfer_1_to_3(sceneT, m1, l2, out[i]);
                acc += out[i].z;
            }
            return acc;
        };

        Object[][] ops = {
            {"construct", construct},
            {"transfer_points", transferPass},
            {"transfer_points_perpendicular", transferPerp},
            {"extract_epipoles_fundamentals", extract},
            {"extract_epipoles_fundamentals_static", extractStatic},
        };
        for (Object[] op : ops) {
            String name = (String) op[0];
            if (!only.isEmpty() && !only.contains(name)) continue;
            Pass pass = (Pass) op[1];
            warmUp(pass, Math.min(nmax, 10000), warmMs);
            for (int n : ns) time(name, pass, n, rounds, minMs);
        }
    }

    static void mapping() {
        DMatrixRMaj[][] cams = randomCameras(20, SEED);
        System.out.println(mappingCheck(cams));
        System.out.println(accuracyCheck());
        // the raw numbers, so the Python driver can compare them with the numpy core
        StringBuilder sb = new StringBuilder("{\"impl\":\"boofcv\",\"check\":\"tensors\",\"items\":[");
        for (int i = 0; i < cams.length; i++) {
            TrifocalTensor B = MultiViewOps.createTrifocal(cams[i][0], cams[i][1], cams[i][2], null);
            sb.append(i == 0 ? "" : ",").append("{\"cameras\":[");
            for (int c = 0; c < 3; c++)
                for (int k = 0; k < 12; k++)
                    sb.append(c + k == 0 ? "" : ",").append(String.format(Locale.ROOT, "%.17g", cams[i][c].data[k]));
            sb.append("],\"T1_T2_T3\":[");
            for (int n = 0; n < 3; n++)
                for (int k = 0; k < 9; k++)
                    sb.append(n + k == 0 ? "" : ",").append(String.format(Locale.ROOT, "%.17g", B.getT(n).data[k]));
            sb.append("]}");
        }
        System.out.println(sb.append("]}"));
    }

    public static void main(String[] args) throws java.io.IOException {
        if (args.length >= 3 && args[0].equals("estimate")) {
            // the estimation benchmark (bench/estimation/boofcv_compare.py)
            EstimationBench.main(Arrays.copyOfRange(args, 1, args.length));
            return;
        }
        if (args.length >= 1 && args[0].equals("mapping")) {
            mapping();
            return;
        }
        if (args.length < 2 || !args[0].equals("bench")) {
            System.err.println("usage: bench [--rounds R] [--min-ms M] [--warmup-ms W] [--only op,op] N [N ...] | mapping");
            System.exit(2);
        }
        int rounds = 7;
        double minMs = 20, warmMs = 1500;
        List<String> only = new ArrayList<>();
        List<Integer> ns = new ArrayList<>();
        for (int a = 1; a < args.length; a++) {
            switch (args[a]) {
                case "--rounds" -> rounds = Integer.parseInt(args[++a]);
                case "--min-ms" -> minMs = Double.parseDouble(args[++a]);
                case "--warmup-ms" -> warmMs = Double.parseDouble(args[++a]);
                case "--only" -> only.addAll(Arrays.asList(args[++a].split(",")));
                default -> {
                    int n = Integer.parseInt(args[a]);
                    if (n <= 0) throw new IllegalArgumentException("N must be positive, got " + n);
                    ns.add(n);
                }
            }
        }
        bench(ns.stream().mapToInt(Integer::intValue).toArray(), rounds, minMs, warmMs, only);
    }
}
