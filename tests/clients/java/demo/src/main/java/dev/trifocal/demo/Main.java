// Demo of the client that openapi-generator (java, library native) generates from openapi.json.
//
// Generate ./client and build as tests/clients/README-section.md shows, then run from a folder
// holding cases.json, with the service in TRIFOCAL_URL and its key in TRIFOCAL_API_KEY. Prints,
// as its last line, the typed answer to each case re-serialised from the generated models.
// With --default-http-version it makes the trifocal/check call with the JDK's default HttpClient
// (HTTP/2 preferred: an h2c upgrade request on http://) and prints that answer instead.
package dev.trifocal.demo;

import com.fasterxml.jackson.databind.JsonNode;
import com.fasterxml.jackson.databind.ObjectMapper;
import dev.trifocal.client.ApiClient;
import dev.trifocal.client.ApiException;
import dev.trifocal.client.api.TrifocalApi;
import dev.trifocal.client.model.LineTransferRequest;
import dev.trifocal.client.model.LineTransferResponse;
import dev.trifocal.client.model.Problem;
import dev.trifocal.client.model.TensorCheckRequest;
import dev.trifocal.client.model.TensorCheckResponse;
import dev.trifocal.client.model.TransferDegeneracy;
import dev.trifocal.client.model.TrifocalFromCamerasRequest;
import dev.trifocal.client.model.TensorFromCamerasResponse;
import java.io.File;
import java.io.IOException;
import java.net.http.HttpClient;
import java.util.LinkedHashMap;
import java.util.List;
import java.util.Map;

public final class Main {
  private Main() {}

  static TensorCheckResponse checkTensor(String baseUrl, String apiKey,
      List<List<List<Double>>> tensor) throws ApiException {
    // README excerpt begin
    ApiClient apiClient = new ApiClient()
        // HTTP/1.1: the JDK's default asks plain-HTTP servers for an h2c upgrade
        .setHttpClientBuilder(HttpClient.newBuilder().version(HttpClient.Version.HTTP_1_1))
        .setRequestInterceptor(request -> request.header("Authorization", "Bearer " + apiKey));
    apiClient.updateBaseUri(baseUrl);
    TrifocalApi trifocal = new TrifocalApi(apiClient);
    TensorCheckResponse answer = trifocal.trifocalCheck(new TensorCheckRequest().tensor(tensor));
    System.out.println(answer.getIsTrifocal() + " " + answer.getDistance());
    // README excerpt end
    return answer;
  }

  public static void main(String[] args) throws Exception {
    ObjectMapper mapper = ApiClient.createDefaultObjectMapper();
    JsonNode cases = mapper.readTree(new File("cases.json"));
    String baseUrl = System.getenv("TRIFOCAL_URL");
    String apiKey = System.getenv("TRIFOCAL_API_KEY");
    TensorCheckRequest check = mapper.treeToValue(cases.get("check"), TensorCheckRequest.class);

    if (args.length == 1 && args[0].equals("--default-http-version")) {
      ApiClient defaults = new ApiClient()
          .setRequestInterceptor(request -> request.header("Authorization", "Bearer " + apiKey));
      defaults.updateBaseUri(baseUrl);
      Map<String, Object> out = new LinkedHashMap<>();
      try {
        out.put("check", new TrifocalApi(defaults).trifocalCheck(check));
      } catch (ApiException e) {
        out.put("error", Map.of("status", e.getCode(), "body", String.valueOf(e.getResponseBody())));
      }
      System.out.println(mapper.writeValueAsString(out));
      return;
    }

    ApiClient apiClient = new ApiClient()
        .setHttpClientBuilder(HttpClient.newBuilder().version(HttpClient.Version.HTTP_1_1))
        .setRequestInterceptor(request -> request.header("Authorization", "Bearer " + apiKey));
    apiClient.updateBaseUri(baseUrl);
    TrifocalApi trifocal = new TrifocalApi(apiClient);
    Map<String, Object> out = new LinkedHashMap<>();

    TensorFromCamerasResponse cameras = trifocal.trifocalFromCameras(
        mapper.treeToValue(cases.get("from_cameras"), TrifocalFromCamerasRequest.class));
    out.put("from_cameras", cameras);

    TensorCheckResponse answer = checkTensor(baseUrl, apiKey, check.getTensor());
    // Doubles, as the compiler checks: a number without format: double would be a Float here.
    Double distance = answer.getDistance();
    List<List<List<Double>>> nearest = answer.getNearest().getTensor();
    if (distance.isNaN() || nearest.size() != 3) {
      throw new IllegalStateException("bad check answer");
    }
    out.put("check", answer);

    LineTransferResponse lines = trifocal.trifocalTransferLines(
        mapper.treeToValue(cases.get("transfer_lines"), LineTransferRequest.class));
    List<List<Double>> linesI = lines.getLinesI();
    List<TransferDegeneracy> codes = lines.getDegeneracies();
    int undefined = 0;
    for (int i = 0; i < linesI.size(); i++) {
      if (linesI.get(i) == null) {
        undefined++;
        if (codes.get(i) == null) {
          throw new IllegalStateException("null item " + i + " without a degeneracy code");
        }
      }
    }
    if (undefined == 0) {
      throw new IllegalStateException("expected an undefined transfer");
    }
    out.put("transfer_lines", lines);

    try {
      trifocal.trifocalFromCameras(
          mapper.treeToValue(cases.get("invalid_from_cameras"), TrifocalFromCamerasRequest.class));
      throw new IllegalStateException("a rank-deficient camera was accepted");
    } catch (ApiException e) {
      // The 422 comes back as the client's typed ApiException, its body the generated Problem.
      Problem problem = mapper.readValue(e.getResponseBody(), Problem.class);
      out.put("invalid_from_cameras", Map.of("status", e.getCode(), "problem", problem));
    }

    System.out.println(mapper.writeValueAsString(out));
  }
}
