package bench;

import boofcv.abst.geo.Estimate1ofTrifocalTensor;
import boofcv.alg.geo.MultiViewOps;
import boofcv.alg.geo.trifocal.RefineThreeViewProjectiveGeometric;
import boofcv.alg.geo.trifocal.TrifocalLinearPoint7;
import boofcv.factory.geo.ConfigRansac;
import boofcv.factory.geo.ConfigTrifocal;
import boofcv.factory.geo.ConfigTrifocalError;
import boofcv.factory.geo.EnumTrifocal;
import boofcv.factory.geo.FactoryMultiView;
import boofcv.factory.geo.FactoryMultiViewRobust;
import boofcv.struct.geo.AssociatedTriple;
import boofcv.struct.geo.TrifocalTensor;
import java.io.BufferedReader;
import java.io.IOException;
import java.io.PrintWriter;
import java.nio.file.Files;
import java.nio.file.Path;
import java.util.ArrayList;
import java.util.Arrays;
import java.util.List;
import java.util.Locale;
import java.util.function.Supplier;
import org.ddogleg.fitting.modelset.ransac.Ransac;
import org.ejml.data.DMatrixRMaj;

/**
 * BoofCV's trifocal estimators on point triplets written by bench/estimation (Python), for the
 * estimation benchmark of issue 27: the same inputs as our estimators, the cameras written back
 * so that Python evaluates every method with one measure (bench/estimation/measures.py).
 *
 * <pre>
 *   java -jar boofcv-harness.jar estimate IN OUT [--rounds R] [--warmup-ms W]
 * </pre>
 *
 * <p>IN: lines "case ID N ITERATIONS THRESHOLD" then N lines "x1 y1 x2 y2 x3 y3" (pixels); the
 * cases whose ID starts with "outliers" go to RANSAC only, the others to the three others.
 * OUT: one JSON object per case and method with the median wall seconds of one estimate over R
 * rounds (after W ms of warm-up on every case, so the JIT has compiled it), P2 and P3 (P1 =
 * [I|0]) row-major, and for RANSAC the indices of its inliers. Methods: linear
 * (TrifocalLinearPoint7), algebraic (FactoryMultiView.trifocal_1, ALGEBRAIC_7: LM over the
 * epipoles, TrifocalAlgebraicPoint7), geometric (RefineThreeViewProjectiveGeometric from the
 * algebraic cameras; its time is the refinement's plus the algebraic start's, as ours starts from
 * our algebraic solution), ransac (FactoryMultiViewRobust.trifocalRansac, ITERATIONS samples,
 * REPROJECTION error, THRESHOLD px on the root of the sum over the three views of the squared
 * distances, as BoofCV squares it).
 */
final class EstimationBench {
    private EstimationBench() {}

    record Case(String id, List<AssociatedTriple> obs, int iterations, double threshold) {}

    static List<Case> read(Path in) throws IOException {
        List<Case> out = new ArrayList<>();
        try (BufferedReader r = Files.newBufferedReader(in)) {
            String line;
            while ((line = r.readLine()) != null) {
                if (line.isBlank()) continue;
                String[] h = line.trim().split("\\s+");
                int n = Integer.parseInt(h[2]);
                List<AssociatedTriple> obs = new ArrayList<>(n);
                for (int i = 0; i < n; i++) {
                    String[] t = r.readLine().trim().split("\\s+");
                    double[] v = Arrays.stream(t).mapToDouble(Double::parseDouble).toArray();
                    obs.add(new AssociatedTriple().setTo(v[0], v[1], v[2], v[3], v[4], v[5]));
                }
                out.add(new Case(h[1], obs, Integer.parseInt(h[3]), Double.parseDouble(h[4])));
            }
        }
        return out;
    }

    /** One estimate: cameras P2, P3 (and inliers for RANSAC), or null on failure. */
    interface Method {
        Object[] run(Case c);
    }

    static Object[] cameras(TrifocalTensor T) {
        DMatrixRMaj P2 = new DMatrixRMaj(3, 4), P3 = new DMatrixRMaj(3, 4);
        MultiViewOps.trifocalToCameraMatrices(T, P2, P3);
        return new Object[] {P2, P3, null};
    }

    static Estimate1ofTrifocalTensor algebraic() {
        ConfigTrifocal cfg = new ConfigTrifocal();
        cfg.which = EnumTrifocal.ALGEBRAIC_7;
        return FactoryMultiView.trifocal_1(cfg);
    }

    static Method linear() {
        TrifocalLinearPoint7 alg = new TrifocalLinearPoint7();
        return c -> {
            TrifocalTensor T = new TrifocalTensor();
            return alg.process(c.obs(), T) ? cameras(T) : null;
        };
    }

    static Method algebraicMethod() {
        Estimate1ofTrifocalTensor alg = algebraic();
        return c -> {
            TrifocalTensor T = new TrifocalTensor();
            return alg.process(c.obs(), T) ? cameras(T) : null;
        };
    }

    static Method geometric() {
        Estimate1ofTrifocalTensor alg = algebraic();
        RefineThreeViewProjectiveGeometric refine = new RefineThreeViewProjectiveGeometric();
        return c -> {
            TrifocalTensor T = new TrifocalTensor();
            if (!alg.process(c.obs(), T)) return null;
            Object[] P = cameras(T);
            DMatrixRMaj P2 = (DMatrixRMaj) P[0], P3 = (DMatrixRMaj) P[1];
            return refine.refine(c.obs(), P2, P3) ? new Object[] {P2, P3, null} : null;
        };
    }

    static Method ransac(long seed) {
        return c -> {
            ConfigTrifocal model = new ConfigTrifocal();
            model.which = EnumTrifocal.LINEAR_7;
            ConfigTrifocalError error = new ConfigTrifocalError();
            error.model = ConfigTrifocalError.Model.REPROJECTION;
            ConfigRansac cr = new ConfigRansac(c.iterations(), c.threshold());
            cr.randSeed = seed;
            Ransac<TrifocalTensor, AssociatedTriple> ransac =
                    FactoryMultiViewRobust.trifocalRansac(model, error, cr);
            if (!ransac.process(c.obs())) return null;
            Object[] P = cameras(ransac.getModelParameters());
            int k = ransac.getMatchSet().size();
            int[] idx = new int[k];
            for (int i = 0; i < k; i++) idx[i] = ransac.getInputIndex(i);
            P[2] = idx;
            return P;
        };
    }

    static String matrix(DMatrixRMaj M) {
        StringBuilder sb = new StringBuilder("[");
        for (int k = 0; k < M.data.length; k++)
            sb.append(k == 0 ? "" : ",").append(String.format(Locale.ROOT, "%.17g", M.data[k]));
        return sb.append(']').toString();
    }

    static void main(String[] args) throws IOException {
        Path in = Path.of(args[0]), outPath = Path.of(args[1]);
        int rounds = 5;
        double warmMs = 3000;
        for (int a = 2; a < args.length; a++) {
            switch (args[a]) {
                case "--rounds" -> rounds = Integer.parseInt(args[++a]);
                case "--warmup-ms" -> warmMs = Double.parseDouble(args[++a]);
                default -> throw new IllegalArgumentException("unknown argument " + args[a]);
            }
        }
        List<Case> cases = read(in);
        String[] names = {"linear", "algebraic", "geometric", "ransac"};
        List<Supplier<Method>> makers = List.of(EstimationBench::linear,
                EstimationBench::algebraicMethod, EstimationBench::geometric, () -> ransac(0));
        try (PrintWriter w = new PrintWriter(Files.newBufferedWriter(outPath))) {
            for (int k = 0; k < names.length; k++) {
                Method method = makers.get(k).get();
                // RANSAC on the cases with outliers, the others on the clean ones
                boolean robust = names[k].equals("ransac");
                List<Case> mine = cases.stream()
                        .filter(c -> c.id().startsWith("outliers") == robust).toList();
                long end = System.nanoTime() + (long) (warmMs * 1e6);
                int passes = 0;
                while (System.nanoTime() < end || passes < 2) {
                    for (Case c : mine) {
                        Object[] r = method.run(c);
                        if (r != null) BoofcvBench.sink += ((DMatrixRMaj) r[0]).data[0];
                    }
                    passes++;
                    if (passes >= 50) break;
                }
                for (Case c : mine) {
                    double[] t = new double[rounds];
                    Object[] res = null;
                    for (int r = 0; r < rounds; r++) {
                        long t0 = System.nanoTime();
                        res = method.run(c);
                        t[r] = (System.nanoTime() - t0) * 1e-9;
                    }
                    StringBuilder sb = new StringBuilder(String.format(Locale.ROOT,
                            "{\"case\":\"%s\",\"method\":\"%s\",\"n\":%d,\"seconds\":%.6e,\"best_seconds\":%.6e",
                            c.id(), names[k], c.obs().size(), BoofcvBench.median(t),
                            Arrays.stream(t).min().getAsDouble()));
                    if (res == null) {
                        sb.append(",\"failed\":true");
                    } else {
                        sb.append(",\"P2\":").append(matrix((DMatrixRMaj) res[0]));
                        sb.append(",\"P3\":").append(matrix((DMatrixRMaj) res[1]));
                        if (res[2] != null) sb.append(",\"inliers\":").append(Arrays.toString((int[]) res[2]));
                    }
                    w.println(sb.append('}'));
                }
                w.flush();
            }
        }
    }
}
