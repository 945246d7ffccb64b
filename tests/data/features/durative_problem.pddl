(define (problem slow-1) (:domain slow) (:init (a)) (:goal (b)))
