// Demo of the client that oapi-codegen generates from openapi.json.
//
// Generate ./trifocal and build as tests/clients/README-section.md shows, then run from a folder
// holding cases.json, with the service in TRIFOCAL_URL and its key in TRIFOCAL_API_KEY. Prints,
// as its last line, the typed answer to each case re-serialised from the generated structs.
package main

import (
	"context"
	"encoding/json"
	"fmt"
	"net/http"
	"os"
	"time"

	"example.com/trifocal-demo/trifocal"
)

// What the generated types must be, checked by the compiler: numbers are float64 (a number
// without `format: double` would be float32), and an undefined transfer item is a nil pointer.
var (
	_ float64                        = trifocal.TensorCheckResponse{}.Distance
	_ [][][]float64                  = trifocal.TensorCheckResponse{}.Nearest.Tensor
	_ []*[]float64                   = trifocal.LineTransferResponse{}.LinesI
	_ []*trifocal.TransferDegeneracy = trifocal.LineTransferResponse{}.Degeneracies
)

type cases struct {
	FromCameras        trifocal.TrifocalFromCamerasJSONRequestBody   `json:"from_cameras"`
	Check              trifocal.TrifocalCheckJSONRequestBody         `json:"check"`
	TransferLines      trifocal.TrifocalTransferLinesJSONRequestBody `json:"transfer_lines"`
	InvalidFromCameras trifocal.TrifocalFromCamerasJSONRequestBody   `json:"invalid_from_cameras"`
}

type invalid struct {
	Status  int               `json:"status"`
	Problem *trifocal.Problem `json:"problem"`
}

func checkTensor(ctx context.Context, baseURL, apiKey string, tensor [][][]float64) (*trifocal.TensorCheckResponse, error) {
	// README excerpt begin
	auth := func(ctx context.Context, req *http.Request) error {
		req.Header.Set("Authorization", "Bearer "+apiKey)
		return nil
	}
	client, err := trifocal.NewClientWithResponses(baseURL, trifocal.WithRequestEditorFn(auth))
	if err != nil {
		return nil, err
	}
	resp, err := client.TrifocalCheckWithResponse(ctx, trifocal.TensorCheckRequest{Tensor: tensor})
	if err != nil {
		return nil, err
	}
	if resp.JSON200 == nil { // a 4xx/5xx is in resp.ApplicationproblemJSON422 and its siblings
		return nil, fmt.Errorf("trifocal/check: %s", resp.Status())
	}
	fmt.Println(resp.JSON200.IsTrifocal, resp.JSON200.Distance, resp.JSON200.Nearest.Tensor[0][0][0])
	// README excerpt end
	return resp.JSON200, nil
}

func run() error {
	ctx, cancel := context.WithTimeout(context.Background(), 60*time.Second)
	defer cancel()
	raw, err := os.ReadFile("cases.json")
	if err != nil {
		return err
	}
	var in cases
	if err := json.Unmarshal(raw, &in); err != nil {
		return err
	}
	baseURL, apiKey := os.Getenv("TRIFOCAL_URL"), os.Getenv("TRIFOCAL_API_KEY")
	client, err := trifocal.NewClientWithResponses(baseURL, trifocal.WithRequestEditorFn(
		func(ctx context.Context, req *http.Request) error {
			req.Header.Set("Authorization", "Bearer "+apiKey)
			return nil
		}))
	if err != nil {
		return err
	}
	out := map[string]any{}

	cameras, err := client.TrifocalFromCamerasWithResponse(ctx, in.FromCameras)
	if err != nil {
		return err
	}
	if cameras.JSON200 == nil {
		return fmt.Errorf("from-cameras: %s %s", cameras.Status(), cameras.Body)
	}
	out["from_cameras"] = cameras.JSON200

	check, err := checkTensor(ctx, baseURL, apiKey, in.Check.Tensor)
	if err != nil {
		return err
	}
	out["check"] = check

	lines, err := client.TrifocalTransferLinesWithResponse(ctx, in.TransferLines)
	if err != nil {
		return err
	}
	if lines.JSON200 == nil {
		return fmt.Errorf("transfer/lines: %s %s", lines.Status(), lines.Body)
	}
	undefined := 0
	for i, line := range lines.JSON200.LinesI {
		if line == nil {
			undefined++
			if lines.JSON200.Degeneracies[i] == nil {
				return fmt.Errorf("transfer/lines: item %d is null without a degeneracy code", i)
			}
		}
	}
	if undefined == 0 {
		return fmt.Errorf("transfer/lines: expected an undefined transfer")
	}
	out["transfer_lines"] = lines.JSON200

	bad, err := client.TrifocalFromCamerasWithResponse(ctx, in.InvalidFromCameras)
	if err != nil {
		return err
	}
	// The 422 comes back typed: the generated Problem struct, decoded by the client.
	if bad.ApplicationproblemJSON422 == nil {
		return fmt.Errorf("invalid from-cameras: no typed 422 (%s %s)", bad.Status(), bad.Body)
	}
	out["invalid_from_cameras"] = invalid{bad.StatusCode(), bad.ApplicationproblemJSON422}

	text, err := json.Marshal(out)
	if err != nil {
		return err
	}
	fmt.Println(string(text))
	return nil
}

func main() {
	if err := run(); err != nil {
		fmt.Fprintln(os.Stderr, err)
		os.Exit(1)
	}
}
