# One place on the track map where the estimator's hypotheses put the tram's front.

string track_id
float64 s_m                      # track position of the front
int8 direction                   # +1: driving towards increasing s, -1: towards decreasing s
float64 probability              # share of the hypotheses' weight at this place
