; n1 -> n2 -> n3, but the goal n0 has no incoming edge: provably unsolvable.
(define (problem oneway1)
  (:domain oneway)
  (:objects n0 n1 n2 n3 - node)
  (:init (at n1) (edge n1 n2) (edge n2 n3) (edge n0 n1))
  (:goal (at n0)))
